"""Reports: built from stored results only; sections appear when their data are present."""
import numpy as np
import pytest

from swimopt.results.report import MUSCLE_GROUPS, _bursts, write_report
from swimopt.results.result import Result, Series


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


# -- sections of the other result kinds (synthetic results, known answers) ------------
from swimopt.results.report import KNEE_FLEXORS, _last_cycle_rows, suit_opposition  # noqa: E402


def test_suit_opposition_counts_and_crossings():
    t = np.linspace(0, 1, 101)[:-1]
    q = 0.4 * np.sin(2 * np.pi * t + 0.3) + 0.1    # departs from neutral 0.1 both ways
    M = -2.0 * (q - 0.1)                           # a restoring moment
    o = suit_opposition(q, M, 0.1)
    assert o["fraction_opposing"] == 1.0 and o["frames_departed"] > 90
    assert len(o["crossings"]) == 2                # twice per cycle (cyclic)
    for i, d0, d1 in o["crossings"]:
        assert min(abs(d0), abs(d1)) <= 0.4 * np.sin(2 * np.pi / 100) + 1e-12
    # an assisting moment is caught
    assert suit_opposition(q, -M, 0.1)["fraction_opposing"] == 0.0


def _comparison_result(tmp_path, compare):
    t = np.linspace(0, 1.2, 61)[:-1]
    pct = t / 1.2
    off, on = (("no_suit", "suit") if compare == "swimsuit"
               else ("no_resistance", "resistance"))
    names = [g[0] for g in KNEE_FLEXORS.values()][:3] + ["recfem_r"]
    series = {"q": Series(np.c_[0.4 * np.sin(2 * np.pi * pct)], ("hip_flexion_r",), "rad")}
    for k, case in enumerate((off, on)):
        # the knee flexors burst at 10-20 % without and 5-25 % with
        lo, hi = (0.10, 0.20) if k == 0 else (0.05, 0.25)
        a = np.where((pct >= lo) & (pct <= hi), 0.5, 0.02)
        series[f"{case}/squared/activations"] = Series(np.tile(a[:, None], (1, len(names))),
                                                       tuple(names), "1")
    scalars = {"cycle_time": (1.2, "s"), "phase/recovery/start": (0.0, "%"),
               "phase/recovery/end": (32.0, "%")}
    if compare == "swimsuit":
        q = series["q"].values[:, 0]
        series["suit/hip_moment"] = Series(-1.5 * q, ("hip_flexion_r",), "N m")
        for case, d in ((off, 0.0), (on, 1.0)):
            series[f"{case}/squared/hip_muscle_forces"] = Series(
                np.c_[100 + 10 * d * np.ones_like(t), 200 - 5 * d * np.ones_like(t)],
                ("flexors", "extensors"), "N")
        series["hip_muscle_force_change/squared"] = Series(
            np.c_[10 * np.ones_like(t), -5 * np.ones_like(t)], ("flexors", "extensors"), "N")
        series[f"{on}/passive/suit_cloth"] = Series(-1.5 * series["q"].values,
                                                    ("hip_flexion_r",), "N m")
        scalars["suit/neutral_angle/hip_flexion_r"] = (0.0, "rad")
    r = Result(kind="breaststroke_kick_comparison", name="cmp", time=t, series=series,
               scalars=scalars, solver={"cases": [off, on], "compare": compare,
                                        "hip_flexors": ["recfem_r"],
                                        "hip_extensors": ["glmax1_r"]})
    return r.save(tmp_path / "solution.h5")


def test_suit_and_passive_sections(tmp_path):
    h5 = _comparison_result(tmp_path, "swimsuit")
    html = write_report([h5], tmp_path / "r.html").read_text()
    assert "Swimsuit: with vs without" in html and "Seed S002" in html
    assert "the same pattern as the seed" in html       # flexors +10 N, extensors -5 N
    assert "at 100 % of the" in html
    assert "Passive contributions per joint" in html and "suit cloth" in html
    assert (tmp_path / "figures" / "suit_comparison.png").exists()
    assert "Knee flexors in the leg recovery" not in html


def test_recovery_timing_section_side_by_side(tmp_path):
    h5 = _comparison_result(tmp_path, "passive_joint_resistance")
    html = write_report([h5], tmp_path / "r.html").read_text()
    assert "Knee flexors in the leg recovery" in html
    # the bursts inside the 0-32 % recovery, per case (frames every 2 %)
    assert "<td>10–20 %</td>" in html and "<td>5–25 %</td>" in html
    assert "no_resistance: bursts in recovery" in html


def test_forward_simulation_sections_use_the_last_cycle(tmp_path):
    T = 2.0
    t = np.linspace(0, 3 * T, 181)
    segs = ("right_upper_arm", "right_forearm", "right_thigh", "right_shank")
    Fx = np.stack([np.sin(2 * np.pi * t / T) * (1 + t) for _ in segs], 1)
    scal = {"cycle_time": (T, "s")}
    for c in (1, 2, 3):
        scal[f"cycle_{c}/mean_speed_m_s"] = (0.5 + 0.1 * c, "m/s")
    r = Result(kind="forward_simulation", name="crawl", time=t,
               series={"fluid_force/propulsive": Series(Fx, segs, "N"),
                       "fluid_force/lateral": Series(0.5 * Fx, segs, "N")}, scalars=scal)
    rows = _last_cycle_rows(r)
    assert t[rows[0]] == pytest.approx(2 * T) and rows[-1] == t.size - 1
    html = write_report([r.save(tmp_path / "s.h5")], tmp_path / "r.html").read_text()
    assert "Swimming simulation" in html and "the last simulated cycle" in html
    # the peak table holds the last cycle's peak |Fx| (growing amplitude: 1 + t)
    peak = np.abs(Fx[rows, 0]).max()
    assert f"<td>{peak:.4g}</td>" in html


def test_muscle_redundancy_activation_is_a_case(tmp_path):
    t = np.linspace(0, 1, 21)
    r = Result(kind="muscle_redundancy", name="inv", time=t,
               series={"activation": Series(0.3 + 0.2 * np.sin(np.c_[t, 2 * t]),
                                            ("bflh_r", "recfem_r"), "1")})
    html = write_report([r.save(tmp_path / "s.h5")], tmp_path / "r.html").read_text()
    assert "Muscle activations" in html and "Activation timing" in html


def _dynamic_result(tmp_path, kind, name, effort):
    t = np.linspace(0, 1.2, 50, endpoint=False)
    coords = ("pelvis_tilt", "pelvis_tx", "hip_flexion_r", "hip_adduction_r",
              "hip_rotation_r", "knee_angle_r", "ankle_angle_r", "subtalar_angle_r")
    q = np.column_stack([0.1 * np.sin(2 * np.pi * t / 1.2 + k) for k in range(len(coords))])
    series = {"q": Series(q, coords, "rad or m"), "u": Series(q * 5, coords, "rad/s"),
              "tracking_reference": Series(q[:, 2:] * 1.01, coords[2:], "rad")}
    scalars = {"cycle_time": (1.2, "s"), "mean_speed": (0.21, "m/s"),
               "effort": (effort, "1"), "iterations": (34.0, "1"),
               "tracking_rms_max_deg": (0.7, "deg")}
    r = Result(kind=kind, name=name, time=t, series=series, scalars=scalars)
    return r.save(tmp_path / f"{name}.h5")


def test_dynamic_section_compares_tracking_and_predictive(tmp_path):
    a = _dynamic_result(tmp_path, "kick_tracking", "kick_tracking", 2.0)
    b = _dynamic_result(tmp_path, "kick_predictive", "predictive_kick", 0.5)
    html = write_report([a, b], tmp_path / "r.html").read_text()
    assert "Dynamic optimisation of the kick" in html
    assert "Predictive effort / tracking effort at the same speed: 0.250" in html
    figs = {p.name for p in (tmp_path / "figures").iterdir()}
    assert "dynamic_joint_angles.svg" in figs and "dynamic_pelvis.png" in figs
    # absent for other kinds
    html2 = write_report([_so_result(tmp_path)], tmp_path / "r2.html").read_text()
    assert "Dynamic optimisation" not in html2


def test_capacity_reserves_and_moment_sources_sections(tmp_path):
    """Synthetic kick-like result: reserves flagged at frames 20-25 under one criterion
    only; the activation sections name them, the criterion comparison uses the other
    frames, the capacity and moment-source sections appear with their figures."""
    t = np.linspace(0, 1.2, 61)
    names = [m for g in MUSCLE_GROUPS.values() for m in g if m.endswith("_r")][:12]
    coords = ("hip_flexion_r", "hip_rotation_r")
    series, scalars, solver = {}, {"cycle_time": (1.2, "s")}, {}
    for k, case in enumerate(("squared", "minmax")):
        a = np.full((61, len(names)), 0.2 + 0.1 * k)
        a[20:26] = 1.0                      # saturated where the reserves work
        series[f"{case}/activations"] = Series(a, tuple(names), "1")
        ex = np.zeros((61, 2))
        if case == "squared":
            ex[20:26, 1] = 1.0
        series[f"{case}/reserve_excess"] = Series(ex, coords, "1")
        scalars[f"{case}/reserve_ratio_max"] = (0.4 if case == "squared" else 0.01, "1")
        solver[f"{case}/reserves"] = {
            "reserve_ratio_max": scalars[f"{case}/reserve_ratio_max"][0],
            "worst_coordinate": "hip_rotation_r", "n_muscle_feasible_frames":
            int(61 - ex.any(1).sum()),
            "flagged": [{"coordinate": "hip_rotation_r", "n_frames": 6,
                         "intervals": [[t[20], t[25]]]}] if case == "squared" else []}
    req = np.column_stack([10 * np.sin(2 * np.pi * t), 50 * np.sin(2 * np.pi * t)])
    series["capacity/required"] = Series(req, coords, "N m")
    series["capacity/max_positive"] = Series(np.full((61, 2), 40.0), coords, "N m")
    series["capacity/max_negative"] = Series(np.full((61, 2), -40.0), coords, "N m")
    series["moments/inertia"] = Series(0.5 * req, coords, "N m")
    series["moments/normal_drag"] = Series(0.5 * req, coords, "N m")
    solver["moment_sources"] = {"hip_rotation_r": [{"segment": "right_foot",
                                                    "peak_moment": 30.0}]}
    h5 = Result(kind="breaststroke_kick", name="kick", time=t, series=series,
                scalars=scalars, solver=solver).save(tmp_path / "solution.h5")
    html = write_report([h5], tmp_path / "report.html").read_text()
    assert "kick · squared: reserves did part of the work</b> in 6 of 61 frames" in html
    assert "kick · minmax: no reserve exceeds 5 %" in html
    # the comparison on the 55 frames no criterion flagged: there both criteria are
    # uniform (0.2 and 0.3), so the mean |difference| is 0.1
    assert "On the muscle-feasible frames" in html and "55 of 61" in html
    assert "<td>0.1</td>" in html
    for text in ("Muscle capacity", "hip_rotation_r (6 frames, 0.40–0.50 s)",
                 "Where the joint moments come from", "right_foot 30.0 N m"):
        assert text in html, text
    figs = {p.name for p in (tmp_path / "figures").iterdir()}
    assert {"capacity_envelope.png", "moment_sources.png"} <= figs


def test_reserve_flags_say_their_kind(tmp_path):
    """A kick-like result whose flags are classified (swimopt.optim.capacity): frames 20-25
    of hip rotation beyond the muscles' capacity, frame 40 of hip flexion the
    criterion's choice (a reserve of 0.8 N m); the note under the activations and the
    reserves table say which is which, with the joints, the cycle percentages and the
    size, and the joint envelope is drawn."""
    t = np.linspace(0, 1.2, 61)
    names = [m for g in MUSCLE_GROUPS.values() for m in g if m.endswith("_r")][:12]
    coords = ("hip_flexion_r", "hip_rotation_r")
    ex, hard, res = np.zeros((61, 2)), np.zeros((61, 2)), np.zeros((61, 2))
    ex[20:26, 1] = hard[20:26, 1] = 1.0
    res[20:26, 1] = 20.0
    ex[40, 0], res[40, 0] = 1.0, -0.8
    req = np.column_stack([10 * np.sin(2 * np.pi * t), 50 * np.sin(2 * np.pi * t)])
    series = {"squared/activations": Series(np.full((61, len(names)), 0.2), tuple(names),
                                            "1"),
              "squared/reserve_excess": Series(ex, coords, "1"),
              "squared/reserve_beyond_capacity": Series(hard, coords, "1"),
              "squared/reserve_moments": Series(res, coords, "N m"),
              "capacity/required": Series(req, coords, "N m"),
              "capacity/max_positive": Series(np.full((61, 2), 40.0), coords, "N m"),
              "capacity/max_negative": Series(np.full((61, 2), -40.0), coords, "N m"),
              "capacity/joint_max_positive": Series(np.full((61, 2), 30.0), coords, "N m"),
              "capacity/joint_max_negative": Series(np.full((61, 2), -30.0), coords,
                                                    "N m")}
    run = {"n_frames": 0, "times": [], "intervals": []}
    solver = {"squared/reserves": {
        "reserve_ratio_max": 0.3, "worst_coordinate": "hip_rotation_r",
        "n_muscle_feasible_frames": 54,
        "flagged": [{"coordinate": "hip_flexion_r", "n_frames": 1,
                     "intervals": [[t[40], t[40]]], "kind": "criterion's choice",
                     "beyond_capacity": dict(run, needed=0.0),
                     "criterion_choice": {"n_frames": 1, "times": [t[40]],
                                          "intervals": [[t[40], t[40]]],
                                          "peak_reserve": 0.8}},
                    {"coordinate": "hip_rotation_r", "n_frames": 6,
                     "intervals": [[t[20], t[25]]], "kind": "beyond capacity",
                     "beyond_capacity": {"n_frames": 6, "times": list(t[20:26]),
                                         "intervals": [[t[20], t[25]]], "needed": 19.5},
                     "criterion_choice": dict(run, peak_reserve=0.0)}]}}
    h5 = Result(kind="breaststroke_kick", name="kick", time=t, series=series,
                scalars={"cycle_time": (1.2, "s"), "squared/reserve_ratio_max": (0.3, "1")},
                solver=solver).save(tmp_path / "solution.h5")
    html = write_report([h5], tmp_path / "report.html").read_text()
    for text in ("Beyond the muscles' capacity (the model is too weak there) in 6 frames "
                 "(33–42 % of the cycle), on hip_rotation_r",
                 "In 1 frames (67–67 % of the cycle), on hip_flexion_r, the reserves are "
                 "the criterion's choice: the muscles could produce the moments, the "
                 "criterion preferred reserves of up to 0.8 N m",
                 "hip_rotation_r (beyond capacity 6 frames, 0.40–0.50 s, unavoidable "
                 "reserve up to 19.5 N m)",
                 # the table cells are HTML-escaped
                 "hip_flexion_r (criterion&#x27;s choice 1 frames, 0.80–0.80 s, reserve up "
                 "to 0.8 N m)", "given the other joints"):
        assert text in html, text


# -- figure rendering: the tight box, parallel rendering ---------------------------------
import io  # noqa: E402
import os  # noqa: E402
import time  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.image as mimage  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402

from swimopt.results import report as report_mod  # noqa: E402
from swimopt.results.report import Figures  # noqa: E402

needs_fork = pytest.mark.skipif(not report_mod._CAN_FORK, reason="forked rendering: Linux")


def _overflowing_figure(seed=0):
    """Labels reaching outside the canvas (long rotated ticks, a y label at the edge)."""
    fig, ax = plt.subplots(figsize=(4.0, 2.5))
    x = np.arange(12)
    ax.bar(x, np.random.default_rng(seed).random(12))
    ax.set_xticks(x, [f"a rather long muscle name {i}" for i in x], rotation=90)
    ax.set_ylabel("peak activation")
    ax.legend(["bars"], loc="best")
    return fig


def test_figure_files_have_matplotlibs_tight_box(tmp_path):
    """The PNG equals matplotlib's own savefig(bbox_inches="tight") at the same dpi
    (pixel for pixel: the same box, one drawing); the SVG spans the same box."""
    figs = Figures(tmp_path)
    html = figs.add(_overflowing_figure(), "t", "caption")
    ref = _overflowing_figure()
    buf = io.BytesIO()
    ref.savefig(buf, format="png", dpi=report_mod._PNG_DPI, bbox_inches="tight")
    plt.close(ref)
    buf.seek(0)
    a, b = mimage.imread(tmp_path / "t.png"), mimage.imread(buf)
    assert a.shape == b.shape and np.array_equal(a, b)
    # the overflowing labels are inside: the box is larger than the 4 x 2.5 in canvas
    assert a.shape[0] > 2.5 * report_mod._PNG_DPI
    head = html[html.find("<svg"):html.find(">", html.find("<svg"))]
    w_pt, h_pt = (float(head.split(f'{k}="')[1].split("pt")[0]) for k in ("width", "height"))
    # points -> pixels at the PNG's dpi; the PNG rounds the box out to whole pixels
    assert w_pt * report_mod._PNG_DPI / 72 == pytest.approx(a.shape[1], abs=1.0)
    assert h_pt * report_mod._PNG_DPI / 72 == pytest.approx(a.shape[0], abs=1.0)
    assert "<figcaption>caption</figcaption>" in html
    assert "<dc:date>" not in (tmp_path / "t.svg").read_text()   # reproducible


@needs_fork
def test_parallel_rendering_equals_serial(tmp_path):
    """Forked rendering (jobs=2 and 3) writes the same report and figure files, byte for
    byte, as rendering in this process (jobs=1)."""
    h5 = _so_result(tmp_path, cases=("squared", "minmax", "third"))
    dyn = [_dynamic_result(tmp_path, "kick_tracking", "kick_tracking", 2.0),
           _dynamic_result(tmp_path, "kick_predictive", "predictive_kick", 0.5)]
    outs = {}
    for jobs in (1, 2, 3):
        out = write_report([h5, *dyn], tmp_path / f"j{jobs}" / "report.html", jobs=jobs)
        files = {p.name: p.read_bytes() for p in (out.parent / "figures").iterdir()}
        outs[jobs] = (out.read_bytes(), files)
    html, files = outs[1]
    assert len(files) >= 2 * 9 and b"\x00" not in html
    assert not [n for n in files if ".tmp-" in n]
    for jobs in (2, 3):
        assert outs[jobs][0] == html
        assert outs[jobs][1] == files
    # every figure is inline once
    text = html.decode()
    assert text.count("<svg") == len(files) // 2
    # the clip paths (referenced by url(#id)) are unique across the inline SVGs
    clip = [s.split('"')[0] for s in text.split('<clipPath id="')[1:]]
    assert clip and len(set(clip)) == len(clip)


@needs_fork
def test_parallel_figures_of_one_name_keep_the_serial_order(tmp_path):
    """Two figures of one name: the file holds the later one (as when rendered in
    order), each inline SVG its own figure."""
    got = {}
    for jobs in (1, 2):
        figs = Figures(tmp_path / f"j{jobs}", jobs=jobs)
        parts = [figs.add(_overflowing_figure(seed), "same", f"c{seed}") for seed in (0, 1)]
        doc = figs.finish("".join(parts))
        got[jobs] = (doc, (tmp_path / f"j{jobs}" / "same.png").read_bytes())
    assert got[1] == got[2]
    first, second = got[1][0].split("</figure>")[:2]
    assert first.split("<svg")[1] != second.split("<svg")[1]


def test_figure_names_with_a_dot_get_files_of_their_own(tmp_path):
    """``power:2.5`` and ``power:2.7`` (criteria with a decimal exponent): two files each,
    and with forked renderers each inline SVG is its own figure (the file names once
    cut at the dot, so both children wrote one file and the report showed it twice)."""
    got = {}
    for jobs in ((1, 2) if report_mod._CAN_FORK else (1,)):
        figs = Figures(tmp_path / f"j{jobs}", jobs=jobs)
        parts = [figs.add(_overflowing_figure(seed), f"effort_power:2.{seed + 5}", "c")
                 for seed in (0, 2)]
        doc = figs.finish("".join(parts))
        names = {p.name for p in (tmp_path / f"j{jobs}").iterdir()}
        assert {"effort_power:2.5.png", "effort_power:2.5.svg", "effort_power:2.7.png",
                "effort_power:2.7.svg"} == names
        first, second = doc.split("</figure>")[:2]
        assert first.split("<svg")[1] != second.split("<svg")[1]
        got[jobs] = doc
    assert len(set(got.values())) == 1


def test_report_jobs_is_serial_off_the_main_thread():
    """A report written from a worker thread (a Dask worker) never forks."""
    import threading

    from swimopt.results.report import report_jobs

    out = []
    th = threading.Thread(target=lambda: out.append(report_jobs()))
    th.start()
    th.join()
    assert out == [1] and 1 <= report_jobs() <= 4


class _ChildOnly(Artist):
    """An artist that fails (or sleeps) when drawn in a process other than this one."""

    def __init__(self, action):
        super().__init__()
        self.pid, self.action = os.getpid(), action

    def draw(self, renderer):
        if os.getpid() != self.pid:
            if self.action == "fail":
                raise RuntimeError("drawing failed in the child")
            time.sleep(60)


@needs_fork
def test_failed_child_rendering_is_redone_here(tmp_path):
    fig = _overflowing_figure()
    fig.axes[0].add_artist(_ChildOnly("fail"))
    figs = Figures(tmp_path, jobs=2)
    doc = figs.finish(figs.add(fig, "t", "c"))
    assert doc.startswith('<figure id="fig-t"><svg') and "\x00" not in doc
    assert doc[doc.find("<svg"):doc.find("<figcaption>")] == \
        (tmp_path / "t.svg").read_text()[(tmp_path / "t.svg").read_text().find("<svg"):]
    assert (tmp_path / "t.png").exists()


@needs_fork
def test_abort_stops_the_children_and_leaves_no_temporaries(tmp_path):
    """An error or a signal in the sections (write_report calls abort): the children
    are stopped (SIGTERM, each unwinds its atomic writes) and waited for."""
    figs = Figures(tmp_path, jobs=2)
    numbers = []
    for name in ("a", "b"):
        fig = _overflowing_figure()
        fig.axes[0].add_artist(_ChildOnly("sleep"))
        numbers.append(fig.number)
        figs.add(fig, name, "c")
    pids = list(figs._running)
    assert len(pids) == 2
    t = time.perf_counter()
    figs.abort()
    assert time.perf_counter() - t < 30          # not the children's 60 s sleep
    for pid in pids:
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)           # reaped: no zombie left
    assert not figs._running and not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]
    assert not set(numbers) & set(plt.get_fignums())   # the figures are closed
