"""Reports: built from stored results only; sections appear when their data are present."""
import numpy as np

from swimopt.report import MUSCLE_GROUPS, _bursts, write_report
from swimopt.result import Result, Series


def _so_result(tmp_path, cases=("squared", "minmax")):
    t = np.linspace(0, 1.2, 61)
    names = [m for g in MUSCLE_GROUPS.values() for m in g if m.endswith("_r")][:12]
    series = {}
    for k, case in enumerate(cases):
        phase = 2 * np.pi * (t / 1.2)[:, None] + np.arange(len(names))[None, :]
        a = 0.3 * (1 + np.sin(phase)) / (1 + k)
        series[f"{case}/activations"] = Series(a, tuple(names), "1")
    r = Result(kind="static_optimization", name="kick", time=t, series=series,
               scalars={"cycle_time": (1.2, "s")})
    return r.save(tmp_path / "solution.h5")


def test_bursts_are_threshold_crossings():
    pct = np.arange(0, 101, 10.0)
    a = np.array([0, 0.2, 0.3, 0, 0, 0.5, 0.5, 0.5, 0, 0, 0.2])
    assert _bursts(pct, a) == [(10, 20), (50, 70), (100, 100)]


def test_activation_sections_and_figures(tmp_path):
    h5 = _so_result(tmp_path)
    out = write_report([h5], tmp_path / "report.html")
    html = out.read_text()
    for text in ("Muscle activations", "Activation timing", "Criterion comparison",
                 "Co-activation index", "Provenance"):
        assert text in html
    figs = {p.name for p in (tmp_path / "figures").iterdir()}
    for name in ("activation_heatmap_0", "activation_heatmap_1", "activation_timing",
                 "criterion_peaks"):
        assert f"{name}.png" in figs and f"{name}.svg" in figs
    assert "<script" not in html or "</script>" in html


def test_single_case_has_no_comparison(tmp_path):
    h5 = _so_result(tmp_path, cases=("squared",))
    html = write_report([h5], tmp_path / "r.html").read_text()
    assert "Activation timing" in html and "Criterion comparison" not in html
