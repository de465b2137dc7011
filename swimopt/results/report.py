"""Self-contained HTML reports built only from stored results (never solving).

``write_report([solution.h5, ...], report.html)`` reads the results (schema in
:mod:`swimopt.results.result`), renders each section whose series are present, embeds every figure
as an inline SVG and also writes the figures to ``figures/`` beside the
report as PNG and SVG. Sections are small functions ``section(results, fig) -> html | None``
listed in :data:`SECTIONS`; a section returns None when its data are absent. The figures
are rendered in forked child processes while the sections build the next ones when CPUs
are idle (:class:`Figures`, :func:`report_jobs`); the report is the same either way.
"""
from __future__ import annotations

import gc
import html
import io
import json
import os
import re
import signal
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..core.errors import ConfigError, FileFormatError
from ..model.anatomy import COORDINATE_MAP
from .result import Result, atomic_path, check_output_dir, check_output_file

__all__ = ["write_report", "SECTIONS", "Figures"]


@dataclass
class Figures:
    """Collects matplotlib figures: saves PNG + SVG files and returns inline HTML.

    With ``jobs`` > 1 (Linux only) each figure is rendered in a forked child process
    while the sections go on building the next ones, at most ``jobs`` at a time; ``add``
    then returns a placeholder for the inline SVG that :meth:`finish` replaces once the
    children are done. The files and the HTML are the same as with ``jobs=1`` (every
    rendering is deterministic, :func:`_render`); a child that fails is redone in this
    process, so its error (if it is one) is raised here. :meth:`finish` (or
    :meth:`abort` on an error) must end every use with ``jobs`` > 1.
    """

    folder: Path
    names: list[str] = field(default_factory=list)
    jobs: int = 1
    # pid -> (index, name, figure) of the running children, oldest first
    _running: dict = field(default_factory=dict, repr=False)
    _svgs: dict = field(default_factory=dict, repr=False)    # index -> inline SVG

    def add(self, fig, name: str, caption: str) -> str:
        self.folder.mkdir(parents=True, exist_ok=True)
        index = len(self.names)
        self.names.append(name)
        if self.jobs > 1 and _CAN_FORK:
            # one file per name: the later figure of a name is written last, as in
            # the serial order
            while any(r[1] == name for r in self._running.values()):
                self._reap_oldest()
            while len(self._running) >= self.jobs:
                self._reap_oldest()
            # SIGINT/SIGTERM held back across the fork: a handler run between fork()
            # and the child's try would take the child into the caller's code, and in
            # the parent before the pid is registered would leave a child untracked
            sigs = {signal.SIGINT, signal.SIGTERM}
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
            try:
                pid = os.fork()
                if pid == 0:                                     # the child
                    code = 1
                    try:
                        # a collection would touch every object of the parent's heap
                        # and so copy its pages; the child is short-lived
                        gc.disable()
                        for sig in sigs:
                            # an ignored signal (a background job) stays ignored
                            if signal.getsignal(sig) is not signal.SIG_IGN:
                                signal.signal(sig, _child_interrupted)
                        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
                        # the test hook pauses the command's own writes only (its
                        # process is the one a test signals; swimopt.core.lifecycle)
                        os.environ.pop("SWIMOPT_TEST_PAUSE", None)
                        _render(fig, self.folder / name, index)
                        code = 0
                    finally:
                        os._exit(code)   # never back into the caller's code, no atexit
                self._running[pid] = (index, name, fig)
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            svg = _placeholder(index)
        else:
            svg = _inline(_render(fig, self.folder / name, index))
            _close(fig)
        return (f'<figure id="fig-{html.escape(name)}">{svg}'
                f"<figcaption>{html.escape(caption)}</figcaption></figure>")

    def _reap_oldest(self) -> None:
        """Wait for the oldest child; read its SVG, or render the figure here when the
        child failed."""
        pid = next(iter(self._running))
        try:
            ok = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) == 0
        except ChildProcessError:       # reaped already (SIGCHLD ignored): redo it
            ok = False
        index, name, fig = self._running.pop(pid)
        base = self.folder / name
        try:
            svg = (_file(base, ".svg").read_bytes().decode("utf-8") if ok
                   else _render(fig, base, index))
        finally:
            _close(fig)
        self._svgs[index] = _inline(svg)

    def finish(self, doc: str) -> str:
        """Wait for the running renderings and put their SVGs into ``doc``."""
        try:
            while self._running:
                self._reap_oldest()
        except BaseException:
            self.abort()
            raise
        if not self._svgs:
            return doc
        return _PLACEHOLDER.sub(lambda m: self._svgs.get(int(m.group(1)), m.group(0)), doc)

    def abort(self) -> None:
        """Stop and wait for the running children (each removes its temporary files)."""
        for pid in self._running:
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for pid, run in list(self._running.items()):
            try:
                os.waitpid(pid, 0)
            except ChildProcessError:
                pass
            _close(run[2])
        self._running.clear()


_PNG_DPI = 110
# os.fork keeps the figures without pickling; on macOS forking after system frameworks
# are loaded is unsafe, on Windows there is no fork
_CAN_FORK = sys.platform.startswith("linux") and hasattr(os, "fork")
_PLACEHOLDER = re.compile("\x00svg-(\\d+)\x00")


def _file(base: Path, suffix: str) -> Path:
    """``base`` + ``suffix``: a figure's name may hold a dot (``power:2.5``), which
    ``with_suffix`` would cut (two figures, one file)."""
    return base.parent / (base.name + suffix)


def _placeholder(index: int) -> str:
    return f"\x00svg-{index}\x00"       # NUL: never in escaped HTML


def _child_interrupted(signum, frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _inline(svg: str) -> str:
    return svg[svg.find("<svg"):]          # drop the XML prolog inside HTML


def _close(fig) -> None:
    import matplotlib.pyplot as plt

    plt.close(fig)


def report_jobs() -> int:
    """Processes that render a report's figures: the CPUs this process may use (at most
    4; a report has about a dozen figures) when at least half a CPU is idle (the tasks
    runnable now besides this one; elsewhere the 1-minute load average), else 1: on
    busy CPUs the children gain no time and cost more CPU in total (measured on 2 busy
    cores: ~20-30 % more than rendering in this process; on 2 idle cores the main
    job's report takes 2.3-2.5 s with two against 3.5-3.6 s in one)."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:
        n = os.cpu_count() or 1
    try:
        # Linux: the tasks runnable right now, this one included (the 1-minute load
        # average would count this command's own solve just before its report)
        with open("/proc/loadavg") as fh:
            busy = int(fh.read().split()[3].split("/")[0]) - 1
    except (OSError, ValueError, IndexError):
        try:
            busy = os.getloadavg()[0]
        except OSError:
            busy = 0.0
    if threading.current_thread() is not threading.main_thread():
        return 1            # e.g. a Dask worker's thread: no fork from a threaded process
    idle = n - busy
    return max(1, min(4, int(round(idle)))) if idle >= 0.5 else 1


def _tight_box(fig):
    """The box (inches) of ``savefig(bbox_inches="tight")`` at the PNG's dpi, computed
    without a drawing (savefig's extra layout pass only matters for figures with a
    layout engine)."""
    import matplotlib.pyplot as plt

    fig.set_dpi(_PNG_DPI)
    if fig.get_layout_engine() is not None:
        fig.draw_without_rendering()
    return fig.get_tightbbox(fig.canvas.get_renderer()).padded(
        plt.rcParams["savefig.pad_inches"])


def _render(fig, base: Path, index: int) -> str:
    """Write ``fig`` as ``base``.png and ``base``.svg (atomically) and return the SVG.

    The tight box (:func:`_tight_box`) is computed once and each format is drawn once
    at that box. SVG text stays text (one path per glyph otherwise); its element ids
    are salted with the figure's index instead of a random number and it carries no
    date, so a report is reproducible and the ids of the inline SVGs of one report
    differ. PNG at zlib level 1: ~3.5x faster to compress than the default 6, ~10 %
    larger files."""
    import matplotlib.pyplot as plt

    bbox = _tight_box(fig)
    with atomic_path(_file(base, ".png")) as tmp:
        fig.savefig(tmp, format="png", dpi=_PNG_DPI, bbox_inches=bbox,
                    pil_kwargs={"compress_level": 1})
    buf = io.StringIO()
    with plt.rc_context({"svg.fonttype": "none", "svg.hashsalt": f"fig{index}"}):
        fig.savefig(buf, format="svg", bbox_inches=bbox, metadata={"Date": None})
    svg = buf.getvalue()
    with atomic_path(_file(base, ".svg")) as tmp:
        tmp.write_text(svg, encoding="utf-8")
    return svg


def _figure(w=6.4, h=3.6):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(w, h))


def _table(rows: Sequence[Sequence[object]], header: Sequence[str]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


# -- sections -----------------------------------------------------------------------------

# Measured passive glide drag (physics/swimmer §Validation): D = k v^n, with the source.
GLIDE_MEASURED = (
    ("Narita et al. 2017, J Biomech 54:123 (flume)", 23.5, 2.0),
    ("Cortesi et al. 2024, JSSM 23:17", 25.0, 2.0),
    ("Haskins et al. 2024, Eur J Comput Mech (tow fit)", 20.0, 2.32),
)


def section_glide(results: Sequence[Result], figs: Figures) -> str | None:
    glide = [r for r in results if r.kind == "glide_drag"]
    if not glide:
        return None
    fig, ax = _figure()
    v_all = np.concatenate([r.series["speed"].values[:, 0] for r in glide])
    vv = np.linspace(max(0.0, v_all.min() * 0.9), v_all.max() * 1.05, 100)
    for label, k, n in GLIDE_MEASURED:
        ax.plot(vv, k * vv ** n, "--", lw=1, label=f"measured: {label}")
    rows = []
    for r in glide:
        v = r.series["speed"].values[:, 0]
        d = r.series["drag"].values[:, 0]
        ax.plot(v, d, "o-", lw=2, label=f"swimopt: {r.name}")
        for vi, di in zip(v, d):
            refs = [k * vi ** n for _, k, n in GLIDE_MEASURED]
            rows.append((r.name, float(vi), float(di), float(min(refs)), float(max(refs))))
    ax.set_xlabel("glide speed (m/s)")
    ax.set_ylabel("passive drag (N)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    out = ["<h2>Passive glide drag</h2>",
           "<p>Streamlined glide (arms overhead, legs extended), fully submerged, SWUM "
           "coefficients of the Swumsuit sample (not tuned to the measurements).</p>",
           figs.add(fig, "glide_drag", "Passive drag against speed, swimopt and measured "
                    "passive-drag fits (Narita 2017, Cortesi 2024)."),
           _table(rows, ("result", "speed (m/s)", "drag (N)", "measured min (N)",
                         "measured max (N)"))]
    return "\n".join(out)


def section_scalars(results: Sequence[Result], figs: Figures) -> str | None:
    rows = [(r.name, k, v, u) for r in results for k, (v, u) in sorted(r.scalars.items())]
    if not rows:
        return None
    return "<h2>Summary values</h2>" + _table(rows, ("result", "quantity", "value", "unit"))


def section_provenance(results: Sequence[Result], figs: Figures) -> str | None:
    parts = ["<h2>Provenance</h2>"]
    for r in results:
        p = dict(r.provenance)
        rows = [("kind", r.kind), ("created (UTC)", p.get("created_utc", "")),
                ("git commit", p.get("git_commit", "")), ("command", p.get("command", "")),
                ("platform", p.get("platform", "")), ("python", p.get("python", ""))]
        rows += [(f"package {k}", v) for k, v in (p.get("packages") or {}).items()]
        rows += [(f"input {k} (sha256)", v) for k, v in (p.get("inputs") or {}).items()]
        rows += [(f"solver {k}", json.dumps(v, default=str)[:300])
                 for k, v in r.solver.items()]
        parts.append(f"<h3>{html.escape(r.name)}</h3>" + _table(rows, ("item", "value")))
        text = p.get("problem_text")
        if text:
            # the settings of a command (swimopt so) are stored as JSON text, which
            # Result.load reads back as a value
            if not isinstance(text, str):
                text = json.dumps(text, indent=1, default=str)
            parts.append("<details><summary>problem file</summary><pre>"
                         f"{html.escape(text)}</pre></details>")
    return "\n".join(parts)


# -- muscle activations (static optimisation, collocation) --------------------------------

THRESHOLD = 0.1   # on/off activation threshold of the seed breaststroke study

# Functional groups, matched on Gait2392 and Rajagopal muscle names (right side).
MUSCLE_GROUPS: dict[str, tuple[str, ...]] = {
    "biceps femoris LH": ("bifemlh_r", "bflh_r"),
    "semitendinosus": ("semiten_r",),
    "tibialis anterior": ("tib_ant_r", "tibant_r"),
    "rectus femoris": ("rect_fem_r", "recfem_r"),
    "vastus lateralis/medialis": ("vas_lat_r", "vas_med_r", "vaslat_r", "vasmed_r"),
    "gluteus maximus": ("glut_max1_r", "glut_max2_r", "glut_max3_r", "glmax1_r", "glmax2_r",
                        "glmax3_r"),
    "adductor magnus/longus": ("add_mag1_r", "add_mag2_r", "add_mag3_r", "add_long_r",
                               "addmagProx_r", "addmagMid_r", "addmagDist_r", "addmagIsch_r",
                               "addlong_r"),
    "tensor fasciae latae": ("tfl_r",),
    "gastrocnemius medialis": ("med_gas_r", "gasmed_r"),
}

# Synthesised EMG windows, % of the kick cycle (0 % = start of leg recovery), main and
# secondary bursts (physics/swimmer §Validation; for judging shape, not for grading).
EMG_WINDOWS: dict[str, tuple[tuple[float, float], ...]] = {
    "biceps femoris LH": ((2, 30), (45, 62)),
    "semitendinosus": ((2, 30), (48, 60)),
    "tibialis anterior": ((15, 42),),
    "rectus femoris": ((10, 28), (30, 55)),
    "vastus lateralis/medialis": ((30, 57),),
    "gluteus maximus": ((32, 58),),
    "adductor magnus/longus": ((42, 62), (0, 5)),
    "tensor fasciae latae": ((15, 40),),
    "gastrocnemius medialis": ((48, 65), (5, 25)),
}

# Agonist–antagonist pairs for the co-activation index.
COACTIVATION_PAIRS = (
    ("knee: rectus femoris / biceps femoris LH", "rectus femoris", "biceps femoris LH"),
    ("knee: vasti / semitendinosus", "vastus lateralis/medialis", "semitendinosus"),
    ("ankle: tibialis anterior / gastrocnemius medialis", "tibialis anterior",
     "gastrocnemius medialis"),
    ("hip: gluteus maximus / rectus femoris", "gluteus maximus", "rectus femoris"),
)


def _integral(y: np.ndarray, t: np.ndarray) -> float:
    """Trapezoidal ∫y dt."""
    return float(np.sum((y[1:] + y[:-1]) * np.diff(t)) / 2)


def _cases(results: Sequence[Result]) -> list[tuple[str, Result, str]]:
    """(label, result, series prefix) of every activation set in the results."""
    out = []
    for r in results:
        for key in sorted(r.series):
            if key in ("activations", "activation") or key.endswith("/activations"):
                prefix = key[: -len(key.rsplit("/", 1)[-1])]
                label = r.name + (f" · {prefix.rstrip('/')}" if prefix else "")
                out.append((label, r, prefix))
    return out


def _act(r: Result, prefix: str):
    """The activation series of a case (``<prefix>activations``, or a muscle-redundancy
    result's ``activation``)."""
    key = prefix + "activations"
    return r.series[key] if key in r.series else r.series[prefix + "activation"]


def _cycle_percent(r: Result) -> np.ndarray:
    if r.time.size == 0:
        return np.zeros(0)
    t = r.time - r.time[0]
    T = r.scalars.get("cycle_time", (t[-1] if t.size else 1.0, "s"))[0] or 1.0
    return 100.0 * t / T


def _group_activation(r: Result, prefix: str, group: str) -> np.ndarray | None:
    s = _act(r, prefix)
    cols = [s.labels.index(m) for m in MUSCLE_GROUPS[group] if m in s.labels]
    return s.values[:, cols].mean(axis=1) if cols else None


def _flagged(r: Result, prefix: str) -> tuple[np.ndarray, list[str]] | None:
    """(N,) bool frames where a reserve exceeds 5 % of its joint's net moment
    (``<prefix>reserve_excess``, :func:`swimopt.optim.capacity.reserve_check`) and the joints
    flagged; None when the result has no reserve check."""
    s = r.series.get(prefix + "reserve_excess")
    if s is None:
        return None
    ex = s.values.astype(bool)
    return ex.any(axis=1), [c for j, c in enumerate(s.labels) if ex[:, j].any()]


def _runs(pct: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Runs of True frames as (first, last) % cycle."""
    return _bursts(pct, np.asarray(mask, float) * (2 * THRESHOLD))


def _shade(ax, pct: np.ndarray, mask: np.ndarray, label: str | None = None) -> None:
    """Highlight the frames ``mask`` (half a frame either side) on ``ax``."""
    half = 0.5 * (pct[1] - pct[0]) if pct.size > 1 else 0.5
    for k, (lo, hi) in enumerate(_runs(pct, mask)):
        ax.axvspan(lo - half, hi + half, color="#f4a3a3", alpha=0.45, lw=0,
                   label=label if k == 0 else None)


def _flag_note(r: Result, prefix: str, label: str) -> str:
    fl = _flagged(r, prefix)
    if fl is None:
        return ""
    mask, joints = fl
    if not mask.any():
        return (f"<p>{html.escape(label)}: no reserve exceeds 5 % of its joint's net "
                "moment; every frame is muscle-feasible.</p>")
    pct = _cycle_percent(r)
    rr = r.scalars.get(prefix + "reserve_ratio_max", (float("nan"), "1"))[0]
    text = (f"<p><b>{html.escape(label)}: reserves did part of the work</b> in "
            f"{int(mask.sum())} of {mask.size} frames (shaded red: "
            + ", ".join(f"{lo:.0f}–{hi:.0f} %" for lo, hi in _runs(pct, mask)) +
            f" of the cycle), on {html.escape(', '.join(joints))}; worst joint reserve "
            f"RMS / net-moment RMS = {rr:.3g}.")
    hard = r.series.get(prefix + "reserve_beyond_capacity")
    if hard is None:
        return text + " The activations there are not what the muscles alone could do.</p>"
    # each flag's kind (swimopt.optim.capacity.ReserveCheck): the muscles could not, or the
    # criterion chose the reserve
    h = hard.values.astype(bool)
    s = r.series[prefix + "reserve_excess"]
    if h.any():
        text += (f" Beyond the muscles' capacity (the model is too weak there) in "
                 f"{int(h.any(axis=1).sum())} frames (" + ", ".join(
                     f"{lo:.0f}–{hi:.0f} %" for lo, hi in _runs(pct, h.any(axis=1)))
                 + " of the cycle), on " + html.escape(", ".join(
                     c for j, c in enumerate(hard.labels) if h[:, j].any())) + ".")
    soft_j = s.values.astype(bool) & ~h
    if soft_j.any():
        res = r.series.get(prefix + "reserve_moments")
        size = (f" of up to {np.abs(res.values[soft_j]).max():.3g} N m"
                if res is not None and res.values.shape == soft_j.shape else "")
        text += (f" In {int(soft_j.any(axis=1).sum())} frames (" + ", ".join(
            f"{lo:.0f}–{hi:.0f} %" for lo, hi in _runs(pct, soft_j.any(axis=1)))
            + " of the cycle), on " + html.escape(", ".join(
                c for j, c in enumerate(hard.labels) if soft_j[:, j].any()))
            + ", the reserves are the criterion's choice: the muscles could produce the "
            f"moments, the criterion preferred reserves{size}.")
    return text + "</p>"


def _bursts(pct: np.ndarray, a: np.ndarray) -> list[tuple[float, float]]:
    on = a >= THRESHOLD
    out, start = [], None
    for i, flag in enumerate(on):
        if flag and start is None:
            start = pct[i]
        if not flag and start is not None:
            out.append((start, pct[i - 1]))
            start = None
    if start is not None:
        out.append((start, pct[-1]))
    return out


def section_activations(results: Sequence[Result], figs: Figures) -> str | None:
    cases = _cases(results)
    if not cases:
        return None
    import matplotlib.pyplot as plt

    parts = ["<h2>Muscle activations</h2>",
             f"<p>Activation on/off threshold {THRESHOLD} (seed paper). Time as % of the "
             "cycle (0 % = start of the leg recovery for the kick).</p>"]
    for i, (label, r, prefix) in enumerate(cases):
        s = _act(r, prefix)
        pct = _cycle_percent(r)
        order = np.argsort(-s.values.max(axis=0))
        show = order[: min(40, len(order))]
        fig, ax = plt.subplots(figsize=(7.5, 0.18 * len(show) + 1.5))
        im = ax.imshow(s.values[:, show].T, aspect="auto", origin="upper", vmin=0,
                       vmax=max(1.0, float(s.values.max())), cmap="viridis",
                       extent=(pct[0], pct[-1], len(show) - 0.5, -0.5))
        ax.set_yticks(range(len(show)), [s.labels[j] for j in show], fontsize=6)
        ax.set_xlabel("% cycle")
        fl = _flagged(r, prefix)
        if fl is not None and fl[0].any():
            # reserve-flagged frames: a red bar above the map
            half = 0.5 * (pct[1] - pct[0]) if pct.size > 1 else 0.5
            for lo, hi in _runs(pct, fl[0]):
                ax.add_patch(plt.Rectangle((lo - half, -0.5), hi - lo + 2 * half, -1.2,
                                           color="#d62728", clip_on=False, lw=0))
        fig.colorbar(im, ax=ax, label="activation")
        parts.append(figs.add(fig, f"activation_heatmap_{i}", f"{label}: activations "
                              f"(the {len(show)} most active muscles; red bar: frames "
                              "where a reserve exceeds 5 % of its joint's net moment)"))
        parts.append(_flag_note(r, prefix, label))
        fig, ax = plt.subplots(figsize=(7.5, 3.6))
        plotted = 0
        for group in MUSCLE_GROUPS:
            a = _group_activation(r, prefix, group)
            if a is not None:
                ax.plot(pct, a, label=group, lw=1.4)
                plotted += 1
        ax.axhline(THRESHOLD, color="k", ls=":", lw=1)
        if fl is not None and fl[0].any():
            _shade(ax, pct, fl[0], "reserves > 5 % of a joint moment")
        ax.set_xlabel("% cycle")
        ax.set_ylabel("activation")
        if plotted:
            ax.legend(fontsize=6, ncol=2)
        ax.grid(alpha=0.3)
        parts.append(figs.add(fig, f"activation_curves_{i}", f"{label}: activation of the "
                              "key kick muscle groups (right leg, mean within a group; "
                              "shaded: reserve-flagged frames)"))
    parts.append(_timing(cases, figs))
    if len(cases) > 1:
        parts.append(_comparison(cases, figs))
    return "\n".join(p for p in parts if p)


def _timing(cases, figs: Figures) -> str:
    import matplotlib.pyplot as plt

    groups = list(MUSCLE_GROUPS)
    fig, ax = plt.subplots(figsize=(7.5, 0.45 * len(groups) + 1.2))
    h = 0.8 / max(len(cases), 1)
    rows = []
    for g_i, group in enumerate(groups):
        for lo, hi in EMG_WINDOWS.get(group, ()):
            ax.add_patch(plt.Rectangle((lo, g_i - 0.45), hi - lo, 0.9, color="0.85", lw=0))
        for c_i, (label, r, prefix) in enumerate(cases):
            a = _group_activation(r, prefix, group)
            if a is None:
                continue
            pct = _cycle_percent(r)
            for lo, hi in _bursts(pct, a):
                y = g_i - 0.4 + c_i * h
                ax.add_patch(plt.Rectangle((lo, y), max(hi - lo, 0.3), h * 0.9,
                                           color=f"C{c_i}", lw=0))
            bursts = _bursts(pct, a)
            dur = sum(hi - lo for lo, hi in bursts)
            rows.append((group, label, "; ".join(f"{lo:.0f}–{hi:.0f} %" for lo, hi in bursts)
                         or "never above threshold", dur))
    ax.set_xlim(0, 100)
    ax.set_ylim(len(groups) - 0.5, -0.5)
    ax.set_yticks(range(len(groups)), groups, fontsize=7)
    ax.set_xlabel("% cycle")
    handles = [plt.Rectangle((0, 0), 1, 1, color=f"C{i}") for i in range(len(cases))]
    handles.append(plt.Rectangle((0, 0), 1, 1, color="0.85"))
    ax.legend(handles, [c[0] for c in cases] + ["EMG windows (synthesised, shape only)"],
              fontsize=6, loc="lower right")
    html_fig = figs.add(fig, "activation_timing", f"Activation above {THRESHOLD} per muscle "
                        "group and case, over the synthesised EMG windows (grey)")
    # Recruitment order: groups sorted by the start of their longest burst.
    order_rows = []
    for label, r, prefix in cases:
        onsets = []
        for group in groups:
            a = _group_activation(r, prefix, group)
            if a is None:
                continue
            bursts = _bursts(_cycle_percent(r), a)
            if bursts:
                lo, hi = max(bursts, key=lambda b: b[1] - b[0])
                onsets.append((lo, group))
        order_rows.append((label, " → ".join(f"{g} ({lo:.0f} %)" for lo, g in
                                             sorted(onsets)) or "none above threshold"))
    return ("<h3>Activation timing</h3>" + html_fig +
            _table(rows, ("muscle group", "case", f"bursts above {THRESHOLD}",
                          "time above threshold (% cycle)")) +
            "<h3>Recruitment order</h3><p>Muscle groups ordered by the onset of their "
            f"longest burst above {THRESHOLD} (seed paper: biceps femoris → rectus femoris "
            "→ tensor fasciae latae → gluteus maximus).</p>" +
            _table(order_rows, ("case", "recruitment order (onset, % cycle)")))


def _comparison(cases, figs: Figures) -> str:
    import matplotlib.pyplot as plt

    # Peak activation per muscle, per case (muscles common to all cases).
    labels = [c[0] for c in cases]
    common = None
    for _, r, prefix in cases:
        names = set(_act(r, prefix).labels)
        common = names if common is None else common & names
    names = sorted(common or [])
    peaks = np.array([[_act(r, prefix).column(n).max() for n in names]
                      for _, r, prefix in cases])
    order = np.argsort(-peaks.max(axis=0))[:30]
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    w = 0.8 / len(cases)
    for i, lab in enumerate(labels):
        ax.bar(np.arange(len(order)) + i * w, peaks[i, order], w, label=lab)
    ax.set_xticks(np.arange(len(order)) + 0.4 - w / 2, [names[j] for j in order],
                  rotation=90, fontsize=6)
    ax.set_ylabel("peak activation")
    ax.legend(fontsize=7)
    parts = ["<h3>Criterion comparison</h3>",
             figs.add(fig, "criterion_peaks", "Peak activation per muscle and criterion "
                      "(the 30 muscles with the highest peaks)")]
    rows = []
    for lab, (_, r, prefix), pk in zip(labels, cases, peaks):
        a = _act(r, prefix).values
        crossings = int(np.sum(np.abs(np.diff((a >= THRESHOLD).astype(int), axis=0))))
        rows.append((lab, float(pk.max()), float(np.mean(pk)),
                     float(np.mean(a.max(axis=1))), crossings))
    parts.append(_table(rows, ("case", "largest peak activation", "mean peak activation",
                               "mean of the per-frame maximum (envelope)",
                               f"threshold crossings ({THRESHOLD}) per cycle, all muscles")))
    parts.append(_feasible_comparison(cases, labels, names))
    rows = []
    for pair, g1, g2 in COACTIVATION_PAIRS:
        for lab, (_, r, prefix) in zip(labels, cases):
            a1, a2 = _group_activation(r, prefix, g1), _group_activation(r, prefix, g2)
            if a1 is None or a2 is None:
                continue
            # Co-activation index: ∫min(a1, a2) / ∫max(a1, a2) (0 = reciprocal, 1 = equal).
            den = _integral(np.maximum(a1, a2), r.time)
            cci = _integral(np.minimum(a1, a2), r.time) / den if den > 0 else 0.0
            rows.append((pair, lab, cci))
    if rows:
        parts.append("<p>Co-activation index ∫min(a₁, a₂) dt / ∫max(a₁, a₂) dt of "
                     "agonist–antagonist pairs (group means).</p>")
        parts.append(_table(rows, ("pair", "case", "co-activation index")))
    return "\n".join(parts)


def _feasible_comparison(cases, labels, names) -> str:
    """The criteria compared on the frames every case's muscles did alone (no reserve
    above 5 % of its joint's net moment under any criterion)."""
    flags = [_flagged(r, prefix) for _, r, prefix in cases]
    if any(f is None for f in flags) or len({r.time.size for _, r, _ in cases}) != 1:
        return ""
    ok = ~np.any([f[0] for f in flags], axis=0)
    r0 = cases[0][1]
    pct = _cycle_percent(r0)
    head = ("<h4>On the muscle-feasible frames</h4><p>Frames where no criterion needed a "
            f"reserve above 5 % of a joint's net moment: {int(ok.sum())} of {ok.size} ("
            + (", ".join(f"{lo:.0f}–{hi:.0f} %" for lo, hi in _runs(pct, ok)) or "none") +
            " of the cycle). Reserve RMS / net-moment RMS, worst joint: " +
            ", ".join(f"{html.escape(lab)} "
                      f"{r.scalars.get(p + 'reserve_ratio_max', (np.nan,))[0]:.3g}"
                      for lab, (_, r, p) in zip(labels, cases)) + ".</p>")
    if not ok.any():
        return head + "<p>No frame is muscle-feasible: the criteria cannot be compared " \
            "on what the muscles do.</p>"
    rows = []
    A = [np.column_stack([_act(r, p).column(n) for n in names])[ok] for _, r, p in cases]
    for lab, a in zip(labels, A):
        rows.append((lab, float(a.max()), float(np.mean(a.max(axis=0))),
                     float(np.mean(a.max(axis=1))), float(np.mean(a.max(axis=1) >= 0.99)),
                     float(np.mean(np.abs(a - A[0])))))
    return head + _table(rows, ("case", "largest peak activation", "mean peak activation",
                                "mean of the per-frame maximum (envelope)",
                                "fraction of frames with a muscle at ≥ 0.99",
                                f"mean |a − a({labels[0]})| over muscles and frames"))


# -- muscle capacity, reserves, moment sources ---------------------------------------------

_CAPACITY_JOINTS = (("hip flexion", "hip_flexion_r"), ("hip adduction", "hip_adduction_r"),
                    ("hip rotation", "hip_rotation_r"), ("knee", "knee_angle_r"),
                    ("ankle", "ankle_angle_r"))


def section_capacity(results: Sequence[Result], figs: Figures) -> str | None:
    """The muscles' generalized-force envelope (``capacity/*``) with the required net
    moment, and per criterion how much the reserves carried."""
    r = next((r for r in results if "capacity/max_positive" in r.series and r.time.size),
             None)
    if r is None:
        return None
    import matplotlib.pyplot as plt

    hi, lo = r.series["capacity/max_positive"], r.series["capacity/max_negative"]
    req = r.series["capacity/required"]
    have = [(t, c) for t, c in _CAPACITY_JOINTS if c in hi.labels]
    if not have:
        have = [(c, c) for c in hi.labels[:5]]
    pct = _cycle_percent(r)
    fig, axes = plt.subplots(1, len(have), figsize=(3 * len(have), 3.2), sharex=True)
    axes = np.atleast_1d(axes)
    rows = []
    jhi, jlo = r.series.get("capacity/joint_max_positive"), r.series.get(
        "capacity/joint_max_negative")
    for ax, (title, c) in zip(axes, have):
        ax.fill_between(pct, lo.column(c), hi.column(c), color="C0", alpha=0.2,
                        label="muscle capacity")
        if jhi is not None and jlo is not None:
            ax.fill_between(pct, jlo.column(c), jhi.column(c), color="C0", alpha=0.3,
                            label="given the other joints")
        ax.plot(pct, req.column(c), color="C3", lw=1.4, label="required")
        out = (req.column(c) > hi.column(c)) | (req.column(c) < lo.column(c))
        if out.any():
            ax.plot(pct[out], req.column(c)[out], "kx", ms=4, label="outside")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("% cycle")
        ax.grid(alpha=0.3)
        rows.append((c, float(req.column(c).min()), float(req.column(c).max()),
                     float(lo.column(c).max()), float(hi.column(c).min()), int(out.sum())))
    axes[0].set_ylabel("generalized force (N m)")
    axes[0].legend(fontsize=6)
    parts = ["<h2>Muscle capacity</h2><p>For each coordinate the largest positive and "
             "negative generalized force the muscles can produce at the frame's fibre "
             "lengths and velocities, activations in [min, 1] (per coordinate in "
             "isolation: the exact LP optimum), beside the required net moment."
             + (" Darker: the range at one coordinate while the muscles give every "
                "other coordinate its required moment (less the reserves no activation "
                "pattern avoids): the frames' joint capacity, which is what the "
                "reserve flags are classified by."
                if "capacity/joint_max_positive" in r.series else "") + "</p>",
             figs.add(fig, "capacity_envelope", "Muscle capacity envelope (shaded) and "
                      "required net moment (right leg); crosses: outside the envelope"),
             _table(rows, ("coordinate", "required min (N m)", "required max (N m)",
                           "weakest negative capacity (N m)",
                           "weakest positive capacity (N m)", "frames outside"))]
    crit_rows = []
    # a kick result keeps them in solver["<criterion>/reserves"], an SO result in
    # solver["stats"]["reserves"]
    solver = dict(r.solver)
    solver.update(r.solver.get("stats") or {})
    for key in sorted(k for k in solver if k == "reserves" or k.endswith("/reserves")):
        rep_ = solver[key]
        if not isinstance(rep_, dict) or "flagged" not in rep_:
            continue
        label = key[: -len("reserves")].rstrip("/") or r.name
        fl = "; ".join(_flag_cell(f) for f in rep_["flagged"]) or "none"
        crit_rows.append((label, float(rep_["reserve_ratio_max"]),
                          str(rep_.get("worst_coordinate")),
                          int(rep_["n_muscle_feasible_frames"]), fl))
    if crit_rows:
        parts.append("<h3>Reserves</h3><p>Reserve RMS / net-moment RMS (worst joint) and "
                     "the frames where a reserve exceeds 5 % of its joint's net moment "
                     "(OpenSim's “model appears too weak”), each either beyond the "
                     "muscles' capacity (no activation pattern keeps that frame's reserves "
                     "within 5 %: the model is too weak there) or the criterion's choice "
                     "(the muscles could, the criterion preferred the reserve).</p>")
        parts.append(_table(crit_rows, ("criterion", "reserve ratio max", "worst joint",
                                        "muscle-feasible frames",
                                        "flagged joints (times)")))
    for w in solver.get("warnings", []) or []:
        parts.append(f"<p><b>warning:</b> {html.escape(str(w))}</p>")
    return "\n".join(parts)


def _flag_cell(f: dict) -> str:
    """One flagged joint of a :meth:`swimopt.optim.capacity.ReserveCheck.flagged` entry: its
    times, split by kind where classified."""
    def iv(runs):
        return ", ".join(f"{a:.2f}–{b:.2f} s" for a, b in runs)

    if "kind" not in f:
        return f"{f['coordinate']} ({f['n_frames']} frames, {iv(f['intervals'])})"
    out = []
    hard, soft = f["beyond_capacity"], f["criterion_choice"]
    if hard["n_frames"]:
        out.append(f"beyond capacity {hard['n_frames']} frames, {iv(hard['intervals'])}, "
                   f"unavoidable reserve up to {hard['needed']:.3g} N m")
    if soft["n_frames"]:
        out.append(f"criterion's choice {soft['n_frames']} frames, "
                   f"{iv(soft['intervals'])}, reserve up to {soft['peak_reserve']:.3g} N m")
    return f"{f['coordinate']} (" + "; ".join(out) + ")"


_MOMENT_TERMS = ("inertia", "gravity", "added_mass", "normal_drag", "tangential_drag",
                 "buoyancy", "passive")


def section_moment_sources(results: Sequence[Result], figs: Figures) -> str | None:
    """The net joint moments split into segment inertia, gravity and the SWUM terms
    (``moments/*``), and the segments whose fluid forces make the hip moments."""
    r = next((r for r in results if any(k.startswith("moments/") for k in r.series)
              and r.time.size), None)
    if r is None:
        return None
    import matplotlib.pyplot as plt

    terms = [t for t in _MOMENT_TERMS if f"moments/{t}" in r.series]
    ref = r.series[f"moments/{terms[0]}"]
    have = [(t, c) for t, c in _CAPACITY_JOINTS if c in ref.labels]
    pct = _cycle_percent(r)
    fig, axes = plt.subplots(1, len(have), figsize=(3 * len(have), 3.2), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (title, c) in zip(axes, have):
        total = 0.0
        for k, t in enumerate(terms):
            y = r.series[f"moments/{t}"].column(c)
            total = total + y
            ax.plot(pct, y, lw=1.1, color=f"C{k}", label=t.replace("_", " "))
        ax.plot(pct, total, "k", lw=1.6, label="net")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("% cycle")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("moment (N m)")
    axes[0].legend(fontsize=6)
    rows = []
    for t, c in have:
        for term in terms:
            y = r.series[f"moments/{term}"].column(c)
            rows.append((c, term, float(np.abs(y).max())))
    parts = ["<h2>Where the joint moments come from</h2><p>Each net moment split into "
             "the inertia of the segments, gravity and the SWUM fluid terms (inverse "
             "dynamics is linear in the loads; the parts sum to the net moment).</p>",
             figs.add(fig, "moment_sources", "Net joint moments (black) and their parts "
                      "(right leg)"),
             _table(rows, ("coordinate", "part", "peak |moment| (N m)"))]
    src = r.solver.get("moment_sources") or {}
    srows = [(c, ", ".join(f"{e['segment']} {e['peak_moment']:.1f} N m" for e in v[:3]))
             for c, v in src.items() if c.endswith("_r")]
    if srows:
        parts.append("<p>Fluid moment by SWUM segment (peak |moment|, largest first): "
                     "which segment's fluid force makes each moment.</p>")
        parts.append(_table(srows, ("coordinate", "segments")))
    return "\n".join(parts)


# -- animated stick figure ----------------------------------------------------------------

# Point pairs drawn as bones when both points are present in the ``stick_figure`` series.
STICK_BONES = (
    ("head", "neck"), ("neck", "thorax"), ("thorax", "lumbar"), ("lumbar", "pelvis"),
    ("pelvis", "hip_r"), ("pelvis", "hip_l"), ("hip_r", "knee_r"), ("hip_l", "knee_l"),
    ("knee_r", "ankle_r"), ("knee_l", "ankle_l"), ("ankle_r", "toe_r"), ("ankle_l", "toe_l"),
    ("ankle_r", "heel_r"), ("ankle_l", "heel_l"), ("heel_r", "toe_r"), ("heel_l", "toe_l"),
    ("neck", "shoulder_r"), ("neck", "shoulder_l"), ("shoulder_r", "elbow_r"),
    ("shoulder_l", "elbow_l"), ("elbow_r", "wrist_r"), ("elbow_l", "wrist_l"),
    ("wrist_r", "finger_r"), ("wrist_l", "finger_l"),
)

_ANIM_JS = """
(function(){
  var d = JSON.parse(document.getElementById('%(id)s-data').textContent);
  var svg = document.getElementById('%(id)s');
  var NS = 'http://www.w3.org/2000/svg';
  function mk(tag, attrs){ var e = document.createElementNS(NS, tag);
    for (var k in attrs) { e.setAttribute(k, attrs[k]); } svg.appendChild(e); return e; }
  var bones = d.bones.map(function(){ return mk('line', {stroke:'#234', 'stroke-width':d.width,
    'stroke-linecap':'round'}); });
  var arrows = d.arrows.map(function(){ return mk('line', {stroke:'#c33',
    'stroke-width':0.008}); });
  var label = mk('text', {x: d.box[0] + 0.02, y: d.box[1] + 0.08, 'font-size': 0.06});
  var frame = 0, last = 0;
  function draw(ts){
    if (ts - last > 1000 * d.dt) { last = ts; frame = (frame + 1) %% d.n;
      var P = d.points[frame];
      d.bones.forEach(function(b, i){ var a = P[b[0]], c = P[b[1]];
        bones[i].setAttribute('x1', a[0]); bones[i].setAttribute('y1', -a[1]);
        bones[i].setAttribute('x2', c[0]); bones[i].setAttribute('y2', -c[1]); });
      d.arrows.forEach(function(a, i){ var v = a.values[frame];
        arrows[i].setAttribute('x1', v[0]); arrows[i].setAttribute('y1', -v[1]);
        arrows[i].setAttribute('x2', v[0] + d.scale * v[2]);
        arrows[i].setAttribute('y2', -(v[1] + d.scale * v[3])); });
      label.textContent = 't = ' + d.t[frame].toFixed(2) + d.unit;
    }
    window.requestAnimationFrame(draw);
  }
  window.requestAnimationFrame(draw);
})();
"""


def section_animation(results: Sequence[Result], figs: Figures) -> str | None:
    r = next((r for r in results if "stick_figure" in r.series and r.time.size), None)
    if r is None:
        return None
    side = _stick_animation(r, "stick-figure", "y")
    if side is None:
        return None
    parts = ["<h2>Animated swimmer</h2><p>Side view moving with the pelvis (x forward, "
             "y up; dashed line: water surface), fluid forces per segment as red arrows "
             f"(scale {side[1]:.3g} m/N).</p>", side[0]]
    top = _stick_animation(r, "stick-figure-top", "z")
    if top is not None:
        parts += ["<p>From above, moving with the pelvis (x forward, up the page: the "
                  "swimmer's left; ground z points right): the legs' sweep out and in, "
                  f"fluid forces in the horizontal plane (scale {top[1]:.3g} m/N).</p>",
                  top[0]]
    return "".join(parts)


def _stick_animation(r: Result, sid: str, axis: str) -> tuple[str, float] | None:
    """The SVG and script of the stick figure in the plane (x, ``axis``): ``"y"`` the
    side view (up), ``"z"`` the view from above (ground z, drawn downwards so that the
    swimmer's right is below the midline). Returns (html, arrow scale m/N)."""
    s = r.series["stick_figure"]
    names = sorted({lab.rsplit("_", 1)[0] for lab in s.labels})
    pts = {n: np.stack([s.column(f"{n}_x"), s.column(f"{n}_{axis}")], axis=1)
           for n in names if f"{n}_x" in s.labels and f"{n}_{axis}" in s.labels}
    if not pts:
        return None
    sign = 1.0 if axis == "y" else -1.0        # the JS draws -v: from above, +z down
    for n in pts:
        pts[n][:, 1] *= sign
    # each frame moved with the pelvis so the figure stays put
    ref = pts.get("pelvis", next(iter(pts.values())))
    shift = np.c_[ref[:, 0], np.zeros(len(ref))] if axis == "y" else ref * 1.0
    rel = {n: v - shift for n, v in pts.items()}
    bones = [(a, b) for a, b in STICK_BONES if a in rel and b in rel]
    arrows = []
    if "fluid_arrows" in r.series:
        fa = r.series["fluid_arrows"]
        segs = sorted({lab.rsplit("_", 1)[0] for lab in fa.labels})
        for seg in segs:
            cols = [f"{seg}_{c}" for c in ("px", f"p{axis}", "fx", f"f{axis}")]
            if all(c in fa.labels for c in cols):
                v = np.stack([fa.column(c) for c in cols], axis=1)
                v[:, 1] *= sign
                v[:, 3] *= sign
                v[:, 0] -= shift[:, 0]
                v[:, 1] -= shift[:, 1]
                arrows.append({"segment": seg, "values": np.round(v, 4).tolist()})
    return _svg_animation(sid, r.time, rel, bones, arrows, surface=axis == "y")


def _svg_animation(sid: str, time: np.ndarray, rel: dict, bones, arrows=(),
                   surface: bool = False, margin: float = 0.15,
                   width: float = 0.012, unit: str = " s") -> tuple[str, float]:
    """An SVG and the script that plays it: ``rel`` name -> (k, 2) point positions (m)
    at the ``time`` (k,) samples, ``bones`` pairs of names drawn as lines, ``arrows``
    (``{"values": (k, 4) [x, y, fx, fy]}``) scaled to 0.3 m for the largest force;
    ``surface``: the water line y = 0; ``unit``: the time label's. Returns (html,
    arrow scale m/N)."""
    allxy = np.concatenate(list(rel.values()))
    lo, hi = allxy.min(axis=0) - margin, allxy.max(axis=0) + margin
    fmax = max((np.abs(np.array(a["values"])[:, 2:]).max() for a in arrows), default=1.0)
    data = {"n": int(time.size), "t": np.round(time, 4).tolist(),
            "dt": float(np.median(np.diff(time))) if time.size > 1 else 0.05,
            "points": [{n: np.round(v[i], 4).tolist() for n, v in rel.items()}
                       for i in range(time.size)],
            "bones": list(bones), "arrows": list(arrows), "scale": 0.3 / max(fmax, 1e-9),
            "box": [float(lo[0]), float(-hi[1])], "width": width, "unit": unit}
    w, h = float(hi[0] - lo[0]), float(hi[1] - lo[1])
    line = (f'<line x1="{lo[0]:.3f}" y1="0" x2="{hi[0]:.3f}" y2="0" stroke="#39c" '
            'stroke-width="0.005" stroke-dasharray="0.03,0.02"/>') if surface else ""
    svg = (f'<svg id="{sid}" viewBox="{lo[0]:.3f} {-hi[1]:.3f} {w:.3f} {h:.3f}" '
           f'width="100%" style="max-height:420px;background:#eef6fb" '
           f'xmlns="http://www.w3.org/2000/svg">{line}</svg>')
    payload = json.dumps(data).replace("</", "<\\/")
    return (svg + f'<script type="application/json" id="{sid}-data">{payload}</script>'
            f"<script>{_ANIM_JS % {'id': sid}}</script>", data["scale"])


# -- fluid forces, joint angles and moments, seed values ----------------------------------

_FLUID_SEGMENTS = (("upper arm", "right_upper_arm"), ("forearm", "right_forearm"),
                   ("thigh", "right_thigh"), ("shank", "right_shank"))


def _fluid_series(r: Result):
    """(propulsive, lateral) per-segment fluid-force series of a result: the kick's
    ``fluid/Fx``/``fluid/Fy`` or a forward simulation's ``fluid_force/propulsive`` /
    ``fluid_force/lateral`` (both ground x = swimming direction, lateral = ground z)."""
    for a, b in (("fluid/Fx", "fluid/Fy"),
                 ("fluid_force/propulsive", "fluid_force/lateral")):
        if a in r.series and b in r.series:
            return r.series[a], r.series[b]
    return None


def _last_cycle_rows(r: Result) -> np.ndarray:
    """Rows of the last cycle when the result spans several (a forward simulation),
    else all rows."""
    T = r.scalars.get("cycle_time", (0.0, "s"))[0]
    t = r.time
    if T > 0 and t.size and t[-1] - t[0] > 1.05 * T:
        return np.flatnonzero(t >= t[-1] - T - 1e-9)
    return np.arange(t.size)


def section_fluid(results: Sequence[Result], figs: Figures) -> str | None:
    r = next((r for r in results if _fluid_series(r) is not None and r.time.size), None)
    if r is None:
        return None
    import matplotlib.pyplot as plt

    rows = _last_cycle_rows(r)
    t = r.time[rows]
    T = r.scalars.get("cycle_time", (float(t[-1] - t[0]) or 1.0, "s"))[0] or 1.0
    pct = 100.0 * (t - t[0]) / T
    fx, fy = _fluid_series(r)
    fig, axes = plt.subplots(2, 2, figsize=(8, 5.2), sharex=True)
    peaks = []
    for ax, (title, seg) in zip(axes.ravel(), _FLUID_SEGMENTS):
        for s, lab in ((fx, "propulsive Fx"), (fy, "lateral Fy")):
            if seg in s.labels:
                ax.plot(pct, s.column(seg)[rows], label=lab)
        if seg in fx.labels and seg in fy.labels:
            peaks.append((f"right {title}", float(np.abs(fx.column(seg)[rows]).max()),
                          float(np.abs(fy.column(seg)[rows]).max())))
        ax.set_title(f"right {title}", fontsize=9)
        ax.axhline(0, color="k", lw=0.5)
        ax.grid(alpha=0.3)
    axes[1, 0].set_xlabel("% cycle")
    axes[1, 1].set_xlabel("% cycle")
    axes[0, 0].set_ylabel("N")
    axes[1, 0].set_ylabel("N")
    axes[0, 0].legend(fontsize=7)
    span = ("the last simulated cycle" if rows.size < r.time.size else "the cycle")
    return (f"<h2>Fluid forces per segment</h2><p>{html.escape(r.name)}: SWUM forces in "
            "ground over " + span + ": x = swimming direction (propulsive), y = lateral "
            "(as the seed paper's Eq. 17–18 and Fig. 8).</p>" +
            figs.add(fig, "fluid_forces", "Propulsive and lateral fluid forces of the "
                     "right upper arm, forearm, thigh and shank over the cycle") +
            _table(peaks, ("segment", "peak |Fx| (N)", "peak |Fy| (N)")))


def section_swimming(results: Sequence[Result], figs: Figures) -> str | None:
    """Forward simulations: per-cycle speed, thrust, power and efficiency."""
    sims = [r for r in results if r.kind == "forward_simulation"]
    if not sims:
        return None
    import matplotlib.pyplot as plt

    parts = ["<h2>Swimming simulation</h2><p>Free 6-DOF body under the prescribed "
             "joint motion and the SWUM fluid forces; per cycle: mean forward speed, "
             "the propulsive efficiency (thrust power / joint power) and its variant "
             "with the positive joint power only.</p>"]
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    for r in sims:
        cyc = sorted({int(k.split("/")[0].split("_")[1]) for k in r.scalars
                      if k.startswith("cycle_") and "/" in k})
        keys = sorted({k.split("/", 1)[1] for k in r.scalars
                       if k.startswith("cycle_") and "/" in k})
        rows = [[c] + [r.scalars.get(f"cycle_{c}/{k}", (float("nan"), ""))[0]
                       for k in keys] for c in cyc]
        parts.append(f"<h3>{html.escape(r.name)}</h3>" + _table(rows, ["cycle"] + keys))
        if "mean_speed_m_s" in keys:
            ax.plot(cyc, [r.scalars[f"cycle_{c}/mean_speed_m_s"][0] for c in cyc], "o-",
                    label=r.name)
    ax.set_xlabel("cycle")
    ax.set_ylabel("mean speed (m/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    parts.append(figs.add(fig, "cycle_speeds", "Mean forward speed per simulated cycle "
                          "(converged when it stops changing)"))
    return "\n".join(parts)


_JOINTS = (("hip flexion", "hip_flexion_r"), ("knee flexion", "knee_angle_r"),
           ("ankle dorsiflexion", "ankle_angle_r"))


def section_joints(results: Sequence[Result], figs: Figures) -> str | None:
    r = next((r for r in results if "q" in r.series and "generalized_forces" in r.series
              and r.time.size), None)
    if r is None:
        return None
    import matplotlib.pyplot as plt

    q, tau = r.series["q"], r.series["generalized_forces"]
    have = [(t, c) for t, c in _JOINTS if c in q.labels and c in tau.labels]
    if not have:
        return None
    pct = _cycle_percent(r)
    fig, axes = plt.subplots(2, len(have), figsize=(3 * len(have), 4.6), sharex=True)
    axes = np.atleast_2d(axes).reshape(2, len(have))
    for k, (title, c) in enumerate(have):
        axes[0, k].plot(pct, np.degrees(q.column(c)))
        axes[0, k].set_title(title, fontsize=9)
        axes[1, k].plot(pct, tau.column(c), color="C3")
        axes[1, k].set_xlabel("% cycle")
        for a in axes[:, k]:
            a.grid(alpha=0.3)
    axes[0, 0].set_ylabel("angle (deg)")
    axes[1, 0].set_ylabel("moment (N m)")
    return ("<h2>Joint angles and moments</h2><p>Right leg; moments from inverse dynamics "
            "with the SWUM loads (positive in the coordinate's positive direction).</p>" +
            figs.add(fig, "joint_angles_moments", "Hip, knee and ankle angles and "
                     "net joint moments over the cycle"))


# The seed paper's reported values (physics/swimmer §Validation), with the swimopt scalar beside.
SEED_VALUES = (
    ("peak fluid force, thigh (N)", 10.9, "peak_fluid_force/right_thigh"),
    ("peak fluid force, shank (N)", 31.2, "peak_fluid_force/right_shank"),
    ("peak fluid force, upper arm (N)", 17.7, "peak_fluid_force/right_upper_arm"),
    ("peak fluid force, forearm (N)", 20.3, "peak_fluid_force/right_forearm"),
    ("peak hip extension moment (N m)", 64.4, "peak_moment/hip_flexion_r/min"),
    ("peak knee extension moment (N m)", 62.4, "peak_moment/knee_angle_r/min"),
    ("peak ankle dorsiflexion moment (N m)", 7.1, "peak_moment/ankle_angle_r/max"),
    ("propulsive efficiency (SWUM, whole stroke)", 0.036, "propulsive_efficiency"),
)


# Kick-only speed (m/s) for the comparison (data/README.md "Kick-only speed in the
# literature"): coaching level, "50 to 75 %" of the speed from the legs (The Swimming
# Triangle, "Kicking is King") applied to a whole-stroke speed at the kick's pace: the
# default's 1.45 m/s at the 100 m pace (1.2 s cycle; physics/swimmer §Kick, synthesised),
# and 1.16-1.41 m/s at the 200 m pace (1.6 s cycle; 12 national-elite 200 m
# breaststrokers, Rev Bras Med Esporte 19(1), 2013). Measured kick-only speeds (Strzała et
# al. 2012, J Hum Kinet 35:133) could not be read here.
KICK_ONLY_SPEED = (0.50 * 1.45, 0.75 * 1.45)
KICK_ONLY_SPEED_BY_PACE = {
    1.2: ("100 m pace: 50–75 % of the default whole-stroke speed of 1.45 m/s "
          "(synthesised)", KICK_ONLY_SPEED),
    1.6: ("200 m pace: 50–75 % of 1.16–1.41 m/s, the whole-stroke speeds of 12 "
          "national-elite 200 m breaststrokers (Rev Bras Med Esporte 19(1), 2013)",
          (0.50 * 1.16, 0.75 * 1.41)),
}


def kick_only_speed_band(cycle_time: float) -> tuple[str, tuple[float, float]]:
    """(source, (low, high) m/s) of the kick-only speed band for the pace nearest to
    ``cycle_time`` (s)."""
    pace = min(KICK_ONLY_SPEED_BY_PACE, key=lambda c: abs(c - cycle_time))
    return KICK_ONLY_SPEED_BY_PACE[pace]


# Whole-stroke speed (m/s) of a national-level breaststroker at the 200 m pace: the
# whole-stroke speeds of 12 national-elite 200 m breaststrokers, 1.16-1.41 m/s (Rev Bras
# Med Esporte 19(1), 2013; the source of swimopt.swimming.kick.CYCLE_TIMES["200m"]); beside it the
# stroke lengths of elite and non-elite males, 2.03 and 1.82 m (Leblanc et al. 2005,
# Int J Sports Med 26:787), at the 1.6 s cycle: 1.14-1.27 m/s.
WHOLE_STROKE_SPEED = (1.16, 1.41)
WHOLE_STROKE_SOURCE = ("whole-stroke speeds of 12 national-elite 200 m breaststrokers, "
                       "1.16–1.41 m/s (Rev Bras Med Esporte 19(1), 2013); stroke lengths "
                       "of 1.82–2.03 m (non-elite to elite males, Leblanc et al. 2005) at "
                       "the 1.6 s cycle give 1.14–1.27 m/s")


def _seed_stroke(r: Result) -> str:
    """The seed table for the whole stroke: seed (whole stroke) | swimopt whole stroke |
    swimopt kick only (``kick_only/...``), then speed and thrust by limb group."""
    rows = []
    for label, seed, key in SEED_VALUES:
        v, k = r.scalars.get(key), r.scalars.get(f"kick_only/{key}")
        rows.append((label, seed, abs(v[0]) if v else "—", abs(k[0]) if k else "—"))
    v = r.scalars.get("mean_speed")
    k = r.scalars.get("kick_only/mean_speed")
    lo, hi = WHOLE_STROKE_SPEED
    out = ("<h2>Seed paper values beside swimopt's</h2><p>Seed: one male breaststroker "
           "(185 cm, 82 kg, national level), measured whole stroke with arms, OpenSim SO "
           "(values as published). swimopt: the synthesised whole stroke (the default kick "
           "and the arm stroke of swimopt.swimming.stroke) — like for like — and the kick alone "
           "(arms streamlined) beside it.</p>" +
           _table(rows, ("quantity", "seed paper (whole stroke)", "swimopt whole stroke",
                         "swimopt kick only")))
    if v:
        out += ("<p>Whole-stroke speed: " + html.escape(WHOLE_STROKE_SOURCE) + ". Why "
                "swimopt's is slower, with the contributions of arms and legs: "
                "data/README.md, “Whole-stroke breaststroke”.</p>" +
                _table([("mean speed, whole stroke (m/s)", f"{lo:.2f}–{hi:.2f}", v[0],
                         f"{v[0] / hi:.2f}–{v[0] / lo:.2f}"),
                        ("mean speed, kick only (m/s)", "—", k[0] if k else "—", "—")],
                       ("quantity", "literature", "swimopt", "swimopt / literature")))
    rows = []
    for g in ("arms", "legs", "trunk"):
        cells = [r.scalars.get(f"{p}thrust_contribution/{g}/{q}")
                 for p in ("", "kick_only/") for q in ("thrust", "drag", "net")]
        if any(cells):
            rows.append([g] + [c[0] if c else "—" for c in cells])
    if rows:
        out += ("<p>Forward fluid force by limb group, cycle means (N): thrust = the mean "
                "of its positive part, drag of its negative part.</p>" +
                _table(rows, ("group", "stroke: thrust", "stroke: drag", "stroke: net",
                              "kick only: thrust", "kick only: drag", "kick only: net")))
    return out


def section_crawl(results: Sequence[Result], figs: Figures) -> str | None:
    """The Swumsuit crawl on the swimmer: speed and efficiency beside the Swumsuit-mode
    run of the same project, the mapping's residuals, the thrust by limb group."""
    r = next((r for r in results if r.kind == "crawl_swimsuit"), None)
    if r is None:
        return None
    sc = r.scalars

    def val(key):
        v = sc.get(key)
        return v[0] if v else "—"

    rows = []
    for label, key, ref in (("mean speed (m/s)", "mean_speed", "swumsuit/mean_speed"),
                            ("propulsive efficiency", "propulsive_efficiency",
                             "swumsuit/propulsive_efficiency")):
        a, b = sc.get(key), sc.get(ref)
        rows.append((label, val(ref), val(key),
                     f"{a[0] / b[0] - 1:+.1%}" if a and b else "—"))
    ratio = sc.get("speed_ratio_to_swumsuit")
    verdict = ""
    if ratio:
        ok = abs(ratio[0] - 1) <= 0.10
        verdict = (f"<p>The mapped crawl's speed is {ratio[0]:.0%} of the Swumsuit-mode "
                   f"run's: {'within' if ok else 'outside'} 10 %. The bodies alone "
                   "(185 cm, 81.5 kg swimmer vs the sample's 1.705 m, 63 kg) predict a "
                   "speed about 2 % higher for the swimmer; the forward force by limb "
                   "group is in the table below (the segments' in data/README.md, “The "
                   "Swumsuit crawl on the swimmer”).</p>")
    mapping = [(seg.replace("mapping/segment_max_error/", ""), v[0])
               for seg, v in sorted(sc.items())
               if seg.startswith("mapping/segment_max_error/") and v[0] > 0.5]
    groups = []
    for g in ("arms", "legs", "trunk"):
        cells = [sc.get(f"thrust_contribution/{g}/{q}") for q in ("thrust", "drag", "net")]
        if any(cells):
            groups.append([g] + [c[0] if c else "—" for c in cells])
    return ("<h2>The Swumsuit crawl on the swimmer</h2><p>The sample crawl's joint motion "
            "mapped onto the swimmer by the orientations of its SWUM cones relative to the "
            "pelvis (swimopt.swimming.crawl), forward-simulated under the SWUM forces, beside "
            "swimopt's Swumsuit-mode run of the same project "
            "(problems/standard_crawl.toml).</p>" +
            _table(rows, ("quantity", "Swumsuit mode (sample body)", "swimmer (mapped)",
                          "difference")) + verdict +
            f"<p>Mapping residual: RMS {val('mapping/rms_error'):.2f}°, largest "
            f"{val('mapping/max_error'):.1f}°; per cone (largest over the cycle, above "
            "0.5°):</p>" + _table(mapping, ("cone", "max residual (deg)")) +
            "<p>Forward fluid force by limb group on the swimmer, cycle means (N):</p>" +
            _table(groups, ("group", "thrust", "drag", "net")))


def section_seed(results: Sequence[Result], figs: Figures) -> str | None:
    st = next((r for r in results if r.kind == "breaststroke_stroke"), None)
    if st is not None:
        return _seed_stroke(st)
    r = next((r for r in results if r.kind.startswith("breaststroke_kick")), None)
    if r is None:
        return None
    rows = []
    for label, seed, key in SEED_VALUES:
        v = r.scalars.get(key)
        rows.append((label, seed, abs(v[0]) if v else "—"))
    out = ("<h2>Seed paper values beside swimopt's</h2><p>Seed: one male breaststroker "
           "(185 cm, 82 kg), measured whole stroke with arms, OpenSim SO (values as "
           "published). swimopt: the synthesised kick alone, arms streamlined, so the arm "
           "forces and the efficiency are not like for like.</p>" +
           _table(rows, ("quantity", "seed paper", "swimopt")))
    v = r.scalars.get("mean_speed")
    if v:
        ct = r.scalars.get("cycle_time", (1.2, "s"))[0]
        source, (lo, hi) = kick_only_speed_band(ct)
        out += ("<p>Kick-only speed: a coaching figure (the legs give 50–75 % of a good "
                "breaststroker's speed; The Swimming Triangle, \u201cKicking is King\u201d) "
                f"at the kick's pace (cycle {ct:g} s), {html.escape(source)}, gives the "
                "range below; measured kick-only speeds (Strzała et al. 2012, "
                "J Hum Kinet 35:133–139) could not be read. Why the synthesised kick is "
                "slower: data/README.md.</p>" +
                _table([("mean speed, kick only (m/s)", f"{lo:.2f}–{hi:.2f}", v[0],
                         f"{v[0] / hi:.2f}–{v[0] / lo:.2f}")],
                       ("quantity", "literature (coaching)", "swimopt",
                        "swimopt / literature")))
    return out


# -- passive elements: per-kind contributions, the swimsuit, joint resistance -------------

_PASSIVE_TITLES = {"joint_resistance": "joint resistance", "ligaments": "ligaments",
                   "suit_seams": "suit seams", "suit_cloth": "suit cloth"}


def _passive_sets(r: Result) -> dict[str, dict[str, object]]:
    """case prefix ('' or 'suit/') -> {element kind: Series} of ``passive/<kind>``."""
    out: dict[str, dict[str, object]] = {}
    for key in sorted(r.series):
        head, sep, kind = key.rpartition("passive/")
        if sep and (head == "" or head.endswith("/")) and "/" not in kind:
            out.setdefault(head, {})[kind] = r.series[key]
    return out


def section_passive(results: Sequence[Result], figs: Figures) -> str | None:
    """Generalized forces applied by the passive elements, per element kind."""
    found = [(r, pre, kinds) for r in results for pre, kinds in _passive_sets(r).items()]
    if not found:
        return None
    import matplotlib.pyplot as plt

    parts = ["<h2>Passive contributions per joint</h2><p>Generalized forces applied by "
             "the model's passive elements, per element kind (positive in the "
             "coordinate's positive direction); the muscles and reserves supply the net "
             "inverse-dynamics moment minus their sum.</p>"]
    rows = []
    for i, (r, pre, kinds) in enumerate(found):
        label = r.name + (f" · {pre.rstrip('/')}" if pre else "")
        for kind, ser in kinds.items():
            v = ser.values
            for j in np.argsort(-np.abs(v).max(axis=0)):
                if np.abs(v[:, j]).max() <= 1e-9:
                    break
                rows.append((label, _PASSIVE_TITLES.get(kind, kind), ser.labels[j],
                             float(v[:, j].max()), float(v[:, j].min()),
                             float(v[:, j].mean())))
        coords = [(t, c) for t, c in _JOINTS
                  if any(c in ser.labels for ser in kinds.values())]
        if r.time.size and coords:
            pct = _cycle_percent(r)
            fig, axes = plt.subplots(1, len(coords), figsize=(3 * len(coords), 2.8),
                                     sharex=True)
            axes = np.atleast_1d(axes)
            for ax, (title, c) in zip(axes, coords):
                for kind, ser in kinds.items():
                    if c in ser.labels:
                        ax.plot(pct, ser.column(c), label=_PASSIVE_TITLES.get(kind, kind))
                ax.set_title(title, fontsize=9)
                ax.set_xlabel("% cycle")
                ax.grid(alpha=0.3)
            axes[0].set_ylabel("passive moment (N m)")
            axes[0].legend(fontsize=6)
            parts.append(figs.add(fig, f"passive_{i}", f"{label}: passive moments at the "
                                  "right hip, knee and ankle per element kind"))
    parts.append(_table(rows[:60], ("case", "element kind", "coordinate", "max (N m or N)",
                                    "min (N m or N)", "mean (N m or N)")))
    return "\n".join(parts)


def _sign_crossings(y: np.ndarray) -> list[int]:
    """Indices i where y changes sign between i and i + 1 (cyclic: the last pair wraps)."""
    s = np.sign(y)
    return [i for i in range(len(y)) if s[i] != 0 and s[(i + 1) % len(y)] != 0
            and s[i] != s[(i + 1) % len(y)]]


def suit_opposition(hip_angle: np.ndarray, moment: np.ndarray, neutral: float,
                    tolerance_deg: float = 1.0) -> dict:
    """How the suit's hip moment opposes the hip angle's departure from the neutral
    angle: the fraction of frames departed by more than ``tolerance_deg`` where
    sign(moment) = -sign(angle - neutral), and at each sign crossing of the moment
    the angle's departure there (it must be near 0: the moment changes sign where the
    angle crosses the neutral angle)."""
    d = hip_angle - neutral
    far = np.abs(d) > np.radians(tolerance_deg)
    opp = np.sign(moment[far]) == -np.sign(d[far])
    cross = _sign_crossings(moment)
    return {"fraction_opposing": float(opp.mean()) if far.any() else 1.0,
            "frames_departed": int(far.sum()),
            "crossings": [(i, float(d[i]), float(d[(i + 1) % len(d)])) for i in cross]}


def kick_cycles(hip_angle: np.ndarray, prominence: float = np.radians(2.0)) -> list[int]:
    """Frames that start the leg's kicks: the cyclic local minima of the hip flexion
    angle (the hip most extended) deeper than ``prominence`` (rad) below the maxima on
    both sides (so that a ripple does not split a kick)."""
    y = np.asarray(hip_angle, float)
    n = y.size
    mins = [i for i in range(n) if y[i] <= y[i - 1] and y[i] < y[(i + 1) % n]]
    maxs = [i for i in range(n) if y[i] >= y[i - 1] and y[i] > y[(i + 1) % n]]
    if not mins or not maxs:
        return mins
    keep = []
    for i in mins:
        before = [j for j in maxs if j < i] or [maxs[-1]]
        after = [j for j in maxs if j > i] or [maxs[0]]
        if min(y[before[-1]], y[after[0]]) - y[i] >= prominence:
            keep.append(i)
    return keep


def kick_peak_timing(hip_angle: np.ndarray, force: np.ndarray) -> list[dict]:
    """Per kick (:func:`kick_cycles`; one per cycle for the breaststroke, three per leg
    for a 6-beat crawl) the fraction of the kick at which ``force`` peaks and at which
    the hip starts extending (its most flexed frame). Kick time 0 = the hip most
    extended."""
    starts = kick_cycles(hip_angle)
    n = len(hip_angle)
    out = []
    for k, i0 in enumerate(starts):
        i1 = starts[(k + 1) % len(starts)] + (n if k + 1 == len(starts) else 0)
        idx = np.arange(i0, i1) % n
        if idx.size < 3:
            continue
        out.append({"start": int(i0), "frames": int(idx.size),
                    "force_peak": float(np.argmax(force[idx]) / idx.size),
                    "extension_start": float(np.argmax(hip_angle[idx]) / idx.size)})
    return out


def section_suit(results: Sequence[Result], figs: Figures) -> str | None:
    """Swimsuit on vs off (seed S002 Fig. 6): hip moment by the suit, hip flexor and
    extensor muscle forces, and their change."""
    r = next((r for r in results if "suit/hip_moment" in r.series and r.time.size), None)
    if r is None:
        return None
    import matplotlib.pyplot as plt

    off, on = (r.solver.get("cases") or ["no_suit", "suit"])[:2]
    pct = _cycle_percent(r)
    hm = r.series["suit/hip_moment"]
    coord = "hip_flexion_r" if "hip_flexion_r" in hm.labels else hm.labels[0]
    q = r.series["q"].column(coord)
    q0 = r.scalars.get(f"suit/neutral_angle/{coord}", (0.0, "rad"))[0]
    M = hm.column(coord)
    keys = sorted(k.split("/", 1)[1] for k in r.series
                  if k.startswith("hip_muscle_force_change/"))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    ax = axes[0]
    ax.plot(pct, np.degrees(q), "k", label="hip flexion angle")
    ax.axhline(np.degrees(q0), color="k", ls=":", lw=0.8)
    ax.set_ylabel("hip flexion (deg)")
    ax2 = ax.twinx()
    ax2.plot(pct, M, "C3", label="suit hip moment")
    ax2.axhline(0, color="C3", lw=0.5)
    ax2.set_ylabel("suit hip flexion moment (N m)", color="C3")
    ax.set_title("(a) hip moment by the suit", fontsize=9)
    ax.set_xlabel("% cycle")
    rows = []
    for k_i, key in enumerate(keys[:1]):
        for case, ls in ((off, "--"), (on, "-")):
            f = r.series[f"{case}/{key}/hip_muscle_forces"]
            axes[1].plot(pct, f.column("flexors"), "C3" + ls, label=f"flexors, {case}")
            axes[1].plot(pct, f.column("extensors"), "C0" + ls, label=f"extensors, {case}")
        d = r.series[f"hip_muscle_force_change/{key}"]
        axes[2].plot(pct, d.column("flexors"), "C3", label="flexors")
        axes[2].plot(pct, d.column("extensors"), "C0", label="extensors")
    axes[1].set_title("(b) hip muscle forces (right leg sums)", fontsize=9)
    axes[2].set_title(f"(c) {on} minus {off}", fontsize=9)
    for ax in axes[1:]:
        ax.set_xlabel("% cycle")
        ax.set_ylabel("N")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    axes[2].axhline(0, color="k", lw=0.5)
    fig.tight_layout(w_pad=2.5)
    html_fig = figs.add(fig, "suit_comparison", "Swimsuit on vs off, as seed S002's Fig. "
                        "6: (a) right hip angle and the suit's hip flexion moment, (b) "
                        "summed hip flexor and extensor muscle forces without (dashed) "
                        "and with (solid) the suit, (c) their change")
    opp = suit_opposition(q, M, q0)
    for key in keys:
        d = r.series[f"hip_muscle_force_change/{key}"]
        rows.append((key, float(d.column("flexors").mean()),
                     float(d.column("flexors").max()), float(d.column("extensors").mean()),
                     float(d.column("extensors").min())))
    cross = "; ".join(f"{pct[i]:.0f}–{pct[(i + 1) % len(pct)]:.0f} % (departure "
                      f"{np.degrees(a):+.1f}° → {np.degrees(b):+.1f}°)"
                      for i, a, b in opp["crossings"]) or "none (the moment keeps its sign)"
    flex = r.solver.get("hip_flexors") or []
    ext = r.solver.get("hip_extensors") or []
    verdict = ""
    crawl = r.kind == "crawl_swimsuit"
    timing = ""
    if keys:
        ext_f = r.series[f"{on}/{keys[0]}/hip_muscle_forces"].column("extensors")
        kicks = kick_peak_timing(q, ext_f)
        if kicks:
            fp = [k["force_peak"] for k in kicks]
            xs = [k["extension_start"] for k in kicks]
            timing = (f"<p>Extensor peak ({on}, {keys[0]}): in each of the "
                      f"{len(kicks)} kick(s) of the right leg (kick time 0 = the hip most "
                      "extended) the summed extensor force peaks at "
                      + ", ".join(f"{v:.2f}" for v in fp) +
                      f" of the kick (mean {np.mean(fp):.2f}); the hip starts extending at "
                      + ", ".join(f"{v:.2f}" for v in xs) +
                      ". Seed S002: the extensors peak at 0.6 of the kick cycle, the start "
                      "of extension.</p>")
    if rows and crawl:
        _, fm, _, em, _ = rows[0]
        same = fm > 0 and em < 0
        frac = opp["fraction_opposing"]
        verdict = ("<p>Seed S002 (a crawl flutter kick, AnyBody, min/max), point by point: "
                   "(1) the suit's hip torque opposes the hip angle — here at "
                   f"{100 * frac:.0f} % of the {opp['frames_departed']} frames departed by "
                   f"more than 1° from the neutral angle ({np.degrees(q0):.0f}°; "
                   f"{'met' if frac >= 0.9 else 'not met'} at ≥ 90 %); (2) with the suit "
                   f"the flexor forces rise and the extensor forces fall — here the mean "
                   f"flexor force changes by {fm:+.1f} N and the extensor force by "
                   f"{em:+.1f} N ({rows[0][0]}): "
                   + ("the same pattern as the seed" if same else
                      "a different pattern from the seed's") +
                   "; (3) the extensor peak time: below. The magnitudes depend on the "
                   "assumed suit parameters (data/suits/default_suit.toml) and on the "
                   "swimmer's muscles, not the seed's AnyBody model.</p>")
    elif rows:
        _, fm, _, em, _ = rows[0]
        same = fm > 0 and em < 0
        verdict = (f"<p>Seed S002 (a crawl flutter kick, AnyBody, min/max) found that the "
                   "suit's hip torque opposes the hip angle (flexing when the hip is "
                   "extended and vice versa) and that with the suit the flexor forces "
                   "increase and the extensor forces decrease (\"the swimwear basically "
                   "acts in the extending direction\"). Here, on the breaststroke kick, "
                   f"the suit's moment opposes the departure from the neutral angle "
                   f"({np.degrees(q0):.0f}°) at {100 * opp['fraction_opposing']:.0f} % of "
                   f"the {opp['frames_departed']} frames departed by more than 1°, and "
                   f"the mean flexor force changes by {fm:+.1f} N, the extensor force by "
                   f"{em:+.1f} N ({rows[0][0]}): "
                   + ("the same pattern as the seed." if same else
                      "a different pattern from the seed's.") +
                   " The breaststroke hip is flexed over most of the cycle (the suit, "
                   "neutral at the standing posture, then pulls towards extension "
                   "throughout), while the flutter kick swings about the neutral angle, "
                   "so S002's torque changes sign twice per kick; the magnitudes depend on "
                   "the assumed suit parameters (data/suits/default_suit.toml).</p>")
    return ("<h2>Swimsuit: with vs without</h2>"
            f"<p>{html.escape(r.name)}: hip moment applied by the suit (seams and cloth) "
            f"on {coord}; sign crossings of the moment: {html.escape(cross)}. Hip "
            f"flexors (moment arm &gt; 5 mm at the mean posture): "
            f"{html.escape(', '.join(flex))}; extensors (&lt; −5 mm): "
            f"{html.escape(', '.join(ext))}.</p>" + html_fig + verdict + timing +
            _table(rows, ("criterion", "flexors: mean change (N)", "flexors: max change (N)",
                          "extensors: mean change (N)", "extensors: min change (N)")))


# Knee flexors (right), matched on Gait2392 and Rajagopal names.
KNEE_FLEXORS: dict[str, tuple[str, ...]] = {
    "biceps femoris LH": ("bifemlh_r", "bflh_r"),
    "biceps femoris SH": ("bifemsh_r", "bfsh_r"),
    "semitendinosus": ("semiten_r",),
    "semimembranosus": ("semimem_r",),
    "gastrocnemius": ("med_gas_r", "lat_gas_r", "gasmed_r", "gaslat_r"),
    "gracilis": ("grac_r",),
    "sartorius": ("sart_r",),
}


def _window_timing(pct, a, lo, hi) -> tuple[str, float, float]:
    """Bursts above THRESHOLD inside [lo, hi] % (clipped), % of the window above it,
    and the peak activation in the window."""
    w = (pct >= lo - 1e-9) & (pct <= hi + 1e-9)
    if not w.any():
        return "—", 0.0, 0.0
    bursts = _bursts(pct[w], a[w])
    frac = 100.0 * float(np.mean(a[w] >= THRESHOLD))
    text = "; ".join(f"{b0:.0f}–{b1:.0f} %" for b0, b1 in bursts) or "never above"
    return text, frac, float(a[w].max())


def section_recovery_timing(results: Sequence[Result], figs: Figures) -> str | None:
    """Passive joint resistance on vs off: the knee flexors' activation timing in the
    leg recovery, side by side."""
    r = next((r for r in results if r.solver.get("compare") == "passive_joint_resistance"
              and r.time.size), None)
    if r is None:
        return None
    import matplotlib.pyplot as plt

    off, on = r.solver["cases"][:2]
    lo = r.scalars.get("phase/recovery/start", (0.0, "%"))[0]
    hi = r.scalars.get("phase/recovery/end", (32.0, "%"))[0]
    pct = _cycle_percent(r)
    crits = sorted(k[len(off) + 1:-len("/activations")] for k in r.series
                   if k.startswith(off + "/") and k.endswith("/activations"))
    parts = [f"<h2>Knee flexors in the leg recovery: joint resistance on vs off</h2>"
             f"<p>{html.escape(r.name)}: activation of the right knee flexors in the leg "
             f"recovery ({lo:.0f}–{hi:.0f} % of the cycle) without ({off}) and with "
             f"({on}) passive joint resistance; threshold {THRESHOLD}. The seed authors' "
             "SWUM-driven simulation matched the measured EMG timing except in the leg "
             "recovery until passive joint resistance was added (Nakashima, KAKEN 18650175); the "
             "synthesised EMG windows of the knee flexors (biceps femoris, "
             "semitendinosus) are 2–30 % (synthesised).</p>"]
    for crit in crits:
        groups = []
        for g, names in KNEE_FLEXORS.items():
            cols = {case: [lab for lab in r.series[f"{case}/{crit}/activations"].labels
                           if lab in names] for case in (off, on)}
            if cols[off]:
                groups.append((g, cols[off]))
        rows = []
        n = len(groups)
        fig, axes = plt.subplots(1, max(n, 1), figsize=(2.4 * max(n, 1), 2.6),
                                 sharey=True)
        axes = np.atleast_1d(axes)
        for ax, (g, names) in zip(axes, groups):
            vals = {}
            for case, ls in ((off, "--"), (on, "-")):
                ser = r.series[f"{case}/{crit}/activations"]
                a = np.mean([ser.column(nm) for nm in names], axis=0)
                vals[case] = _window_timing(pct, a, lo, hi)
                ax.plot(pct, a, ls, label=case)
            ax.axvspan(lo, hi, color="0.9", lw=0)
            for case in (off, on):
                fl = _flagged(r, f"{case}/{crit}/")
                if fl is not None and fl[0].any():
                    _shade(ax, pct, fl[0])      # reserve-flagged frames
            ax.axhline(THRESHOLD, color="k", ls=":", lw=0.8)
            ax.set_title(g, fontsize=8)
            ax.set_xlabel("% cycle")
            rows.append((g, vals[off][0], vals[off][1], vals[off][2],
                         vals[on][0], vals[on][1], vals[on][2]))
        axes[0].set_ylabel("activation")
        axes[0].legend(fontsize=6)
        if rows:
            dpk = [100 * (r_[6] - r_[3]) / r_[3] for r_ in rows if r_[3] > 0]
            dfr = [r_[5] - r_[2] for r_ in rows]
            same = sum(r_[1] == r_[4] for r_ in rows)
            knee = next((c for c in ("knee_angle_r",)
                         if f"{on}/passive/joint_resistance" in r.series and
                         c in r.series[f"{on}/passive/joint_resistance"].labels), None)
            kt = ""
            if knee:
                w = (pct >= lo) & (pct <= hi)
                kv = r.series[f"{on}/passive/joint_resistance"].column(knee)[w]
                kt = (f" The passive resistance moment at the knee in the recovery ranges "
                      f"{kv.min():.2f} to {kv.max():.2f} N m.")
            parts.append(f"<p>{crit}: the bursts in the recovery are unchanged for "
                         f"{same} of {len(rows)} knee flexors; the time above threshold "
                         f"changes by {min(dfr):+.0f} to {max(dfr):+.0f} % of the recovery "
                         f"and the peak activation by {min(dpk, default=0):+.1f} to "
                         f"{max(dpk, default=0):+.1f} %.{kt}</p>")
        parts.append(figs.add(fig, f"recovery_knee_flexors_{crit}", f"{crit}: right knee "
                              f"flexor activations without (dashed) and with (solid) "
                              f"passive joint resistance; grey: leg recovery; red: "
                              f"frames where a reserve exceeds 5 % of its joint's "
                              f"net moment"))
        parts.append(_table(rows, (
            "knee flexor", f"{off}: bursts in recovery", f"{off}: % of recovery above",
            f"{off}: peak", f"{on}: bursts in recovery", f"{on}: % of recovery above",
            f"{on}: peak")))
    return "\n".join(parts)


# -- dynamic optimisation (kick tracking / predictive kick) -------------------------------
_DYN_KINDS = ("kick_tracking", "kick_predictive")
_DYN_ROWS = (("mean_speed", "mean speed (m/s)"), ("effort", "effort ∫(Σe² + Σρ² + Σc²)"),
             ("muscle_effort", "  muscles ∫Σe²"), ("reserve_effort", "  reserves ∫Σρ²"),
             ("torque_effort", "  torques ∫Σc²"),
             ("tracking_rms_max_deg", "tracking RMS, worst joint (deg)"),
             ("reserve_ratio_max", "reserve RMS / joint moment RMS, worst joint"),
             ("reserve_ratio_all", "reserve RMS / joint moment RMS, all leg joints"),
             ("peak_activation", "peak activation"),
             ("min_inter_leg_distance", "min knee/ankle/heel separation (m)"),
             ("iterations", "Ipopt iterations"), ("timing/solve_s", "Ipopt wall time (s)"),
             ("timing/per_iteration_s", "time per iteration (s)"),
             ("timing/function_evaluations_s", "  in function evaluations (s)"),
             ("timing/ipopt_internal_s", "  in Ipopt (KKT factorisation etc.) (s)"),
             ("resim_max_leg_joint_deviation_deg",
              "re-simulation: worst leg joint deviation over the cycle (deg)"),
             ("resim_half_cycle_joint_deviation_deg",
              "re-simulation: worst joint deviation, first half cycle (deg)"),
             ("resim_max_pelvis_position_deviation_m",
              "re-simulation: pelvis position deviation (m)"),
             ("resim_mean_speed", "re-simulation: mean speed (m/s)"),
             ("resim_max_fin_deviation_deg",
              "re-simulation: worst fin joint deviation (deg)"),
             ("forward/mean_speed", "forward simulation (prescribed joints): speed (m/s)"),
             ("forward/fin_amplitude_deg", "largest fin joint angle (deg)"),
             ("forward/fin_deviation_max_deg",
              "forward simulation: worst fin joint deviation (deg)"),
             ("forward/fin_deviation_rms_deg",
              "forward simulation: RMS fin joint deviation (deg)"))
_DYN_JOINTS = (("hip flexion", "hip_flexion_r"), ("hip adduction", "hip_adduction_r"),
               ("hip rotation", "hip_rotation_r"), ("knee flexion", "knee_angle_r"),
               ("tibial rotation", "knee_rotation_r"), ("ankle", "ankle_angle_r"),
               ("subtalar", "subtalar_angle_r"))


def section_dynamic(results: Sequence[Result], figs: Figures) -> str | None:
    dyn = [r for r in results if r.kind in _DYN_KINDS]
    if not dyn:
        return None
    import matplotlib.pyplot as plt

    rows = []
    for key, label in _DYN_ROWS:
        vals = [r.scalars[key][0] if key in r.scalars else None for r in dyn]
        if any(v is not None for v in vals):
            rows.append([label] + [_fmt(v) if v is not None else "—" for v in vals])
    parts = ["<h2>Dynamic optimisation of the kick</h2>",
             "<p>Direct collocation with the swimmer's pelvis unactuated (moved by the SWUM "
             "fluid forces, gravity and buoyancy only), muscles plus penalised reserves on "
             "the legs, torque actuators on the trunk, neck and arms. The predictive kick "
             "minimises the same effort at the tracking solution's mean speed; the "
             "re-simulation integrates the explicit dynamics open loop under the optimal "
             "controls (scipy solve_ivp), so low-inertia joints drift.</p>",
             _table(rows, ["quantity"] + [f"{r.name} ({r.kind})" for r in dyn])]
    track = next((r for r in dyn if r.kind == "kick_tracking"), None)
    pred = next((r for r in dyn if r.kind == "kick_predictive"), None)
    if track is not None and pred is not None and "effort" in track.scalars:
        ratio = pred.scalars["effort"][0] / track.scalars["effort"][0]
        parts.append(f"<p>Predictive effort / tracking effort at the same speed: "
                     f"{ratio:.3f}.</p>")
    fig, axes = plt.subplots(2, 4, figsize=(12.0, 5.2), sharex=True)
    for ax, (title, c) in zip(axes.ravel(), _DYN_JOINTS):
        ref_drawn = False
        for i, r in enumerate(dyn):
            pct = _cycle_percent(r)
            if "q" in r.series and c in r.series["q"].labels:
                ax.plot(pct, np.degrees(r.series["q"].column(c)), color=f"C{i}",
                        label=r.name)
            ref = r.series.get("tracking_reference")
            if ref is not None and c in ref.labels and not ref_drawn:
                ax.plot(pct, np.degrees(ref.column(c)), "k--", lw=1, label="reference kick")
                ref_drawn = True
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(_DYN_JOINTS):]:
        ax.set_visible(False)
    for ax in axes[1]:
        ax.set_xlabel("% cycle")
    axes[0, 0].set_ylabel("angle (deg)")
    axes[1, 0].set_ylabel("angle (deg)")
    axes[0, 0].legend(fontsize=6)
    parts.append(figs.add(fig, "dynamic_joint_angles", "Right-leg joint angles of the "
                          "dynamic solutions and the tracked kick"))
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.2))
    for i, r in enumerate(dyn):
        pct = _cycle_percent(r)
        if "u" in r.series and "pelvis_tx" in r.series["u"].labels:
            axes[0].plot(pct, r.series["u"].column("pelvis_tx"), color=f"C{i}",
                         label=r.name)
        if "q" in r.series and "pelvis_tilt" in r.series["q"].labels:
            axes[1].plot(pct, np.degrees(r.series["q"].column("pelvis_tilt")),
                         color=f"C{i}", label=r.name)
    axes[0].set_ylabel("pelvis forward speed (m/s)")
    axes[1].set_ylabel("pelvis tilt (deg)")
    for ax in axes:
        ax.set_xlabel("% cycle")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    parts.append(figs.add(fig, "dynamic_pelvis", "The free pelvis: forward speed and "
                          "tilt over the cycle (moved by the water only)"))
    finned = [r for r in dyn if "fin/q" in r.series]
    if finned:
        fig, ax = _figure(6.4, 3.2)
        for i, r in enumerate(finned):
            s_ = r.series["fin/q"]
            right = [c for c in s_.labels if not c.endswith("_l")]
            for j, c in enumerate(right):
                ax.plot(_cycle_percent(r), np.degrees(s_.column(c)), color=f"C{j}",
                        ls=("-", "--", ":")[i % 3], label=f"{r.name}: {c}")
        ax.set_xlabel("% cycle")
        ax.set_ylabel("fin joint angle (deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
        parts.append(figs.add(fig, "dynamic_fins", "The passive fin joints (root to tip) "
                              "of the optimum: states of the OCP driven by the foot, the "
                              "springs, dampers and the water"))
    return "".join(parts)


def section_fins(results: Sequence[Result], figs: Figures) -> str | None:
    """Kicks with and without fins (kind ``kick_fins``): speeds, the thrust split between
    the body and the fins, the thrust per plate, and the fin's side view over the cycle
    (snapshots of the first fin's plate chain relative to the foot)."""
    r = next((r for r in results if r.kind == "kick_fins"), None)
    if r is None:
        return None
    sc = r.scalars
    kicks = [k for k in ("flutter", "dolphin") if f"{k}/fins/mean_speed" in sc]

    def val(key):
        v = sc.get(key)
        return v[0] if v else "—"

    rows = []
    for k in kicks:
        gain = sc.get(f"{k}/speed_gain")
        rows.append((k, val(f"{k}/no_fins/mean_speed"), val(f"{k}/fins/mean_speed"),
                     f"{gain[0]:+.0%}" if gain else "—", val(f"{k}/fins/thrust_body"),
                     val(f"{k}/fins/thrust_fins"), val(f"{k}/fins/fin_tip_angle_max")))
    out = ("<h2>Kicks with fins</h2><p>The same prescribed leg kinematics with and "
           "without the fins (passive five-plate chains on the feet, SWUM forces on the "
           "plates; problems/kick_fins.toml). Last simulated cycle.</p>" +
           _table(rows, ("kick", "speed without fins (m/s)", "speed with fins (m/s)",
                         "gain", "thrust of the body (N)", "thrust of the fins (N)",
                         "max fin tip angle (rad)")))
    so_rows = []
    for k in kicks:
        for case, label in (("no_fins", "without fins"), ("fins", "with fins")):
            key = f"{k}/{case}"
            if f"{key}/peak_activation" not in sc:
                continue
            ankle = sc.get(f"{key}/peak_moment/ankle_angle_r")
            case_info = next((c for c in r.solver.get("cases", [])
                              if c.get("kick") == k and c.get("case") == case), {})
            nf = val(f"{key}/n_so_frames")
            so_rows.append((k, label, ankle[0] if ankle else "—",
                            val(f"{key}/peak_activation"),
                            val(f"{key}/mean_peak_activation"), val(f"{key}/mean_activation"),
                            f"{sc[f'{key}/reserve_ratio_all'][0]:.0%}"
                            if f"{key}/reserve_ratio_all" in sc else "—",
                            f"{val(f'{key}/n_reserve_frames'):.0f} / {nf:.0f}"
                            if isinstance(nf, float) else "—",
                            val(f"{key}/n_infeasible"),
                            case_info.get("muscle_paths", "—")))
    if so_rows:
        paths = sorted({f"{c['kick']}: {c.get('muscle_paths')} "
                        f"({c.get('muscle_paths_reason', '')})"
                        for c in r.solver.get("cases", []) if c.get("muscle_paths")})
        out += ("<h3>Muscle activations with and without fins</h3><p>Static optimisation "
                "along the analysed cycle (sum of squared activations, reserve actuators "
                "on every coordinate; the joint moments from the simulation's inverse "
                "dynamics, which with fins include the fins' wrenches on the feet). "
                "Reserve share: RMS of the reserves' moments over the RMS of the net "
                "moments, pooled over the muscle-actuated coordinates; frames with "
                "reserves: any coordinate's reserve above 5 % of its net moment; frames "
                "not solved: the dual Newton solver did not converge (their activations "
                "are its last iterate). Muscle paths: " + html.escape("; ".join(paths)) +
                ".</p>" +
                _table(so_rows, ("kick", "case", "peak right ankle moment (N m)",
                                 "peak activation", "mean of the frames' peak",
                                 "mean activation", "reserve share",
                                 "frames with reserves", "frames not solved",
                                 "muscle paths")))
    pct = r.time
    lengths = list(r.solver.get("fin_plate_lengths_m", []))
    for k in kicks:
        d = r.series.get(f"{k}/fins/fin_deflection")
        tp = r.series.get(f"{k}/fins/thrust_by_plate")
        if d is None or tp is None or not lengths:
            continue
        n = len(lengths)
        fig, ax0 = _figure(9.0, 3.4)
        ax0.remove()
        ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
        for i in range(0, pct.size - 1, 10):
            th = np.cumsum(d.values[i, :n])
            x = np.concatenate([[0.0], np.cumsum(np.asarray(lengths) * np.cos(th))])
            y = np.concatenate([[0.0], np.cumsum(np.asarray(lengths) * np.sin(th))])
            ax1.plot(x, y, "-o", ms=2, color=str(0.8 * i / pct.size), label=f"{pct[i]:.0f} %")
        ax1.set_aspect("equal")
        ax1.set_xlabel("along the foot (m)")
        ax1.set_ylabel("across (m)")
        ax1.legend(fontsize=6, ncol=2)
        ax1.set_title("first fin, side view (foot frame)", fontsize=8)
        for j in range(n):
            ax2.plot(pct, tp.values[:, j] + tp.values[:, n + j] if tp.values.shape[1] >= 2 * n
                     else tp.values[:, j], label=f"plate {j + 1}")
        ax2.set_xlabel("% cycle")
        ax2.set_ylabel("forward force, both fins (N)")
        ax2.legend(fontsize=6)
        out += figs.add(fig, f"fins_{k}", f"{k} kick: the first fin's shape every 10 % of "
                        "the cycle, and the forward fluid force on each plate")
        # the same chain, animated over the cycle (side view, foot frame)
        th = np.cumsum(d.values[:, :n], axis=1)
        L = np.asarray(lengths)
        xs = np.concatenate([np.zeros((pct.size, 1)), np.cumsum(L * np.cos(th), 1)], 1)
        ys = np.concatenate([np.zeros((pct.size, 1)), np.cumsum(L * np.sin(th), 1)], 1)
        rel = {f"p{j}": np.stack([xs[:, j], ys[:, j]], 1) for j in range(n + 1)}
        anim, _ = _svg_animation(f"fin-{k}", pct, rel,
                                 [(f"p{j}", f"p{j + 1}") for j in range(n)], margin=0.05,
                                 width=0.006, unit=" % of the cycle")
        out += (f"<p>{k} kick, the first fin animated (side view in the foot frame, root "
                "at the origin, the foot's long axis to the right; time in % of the "
                "cycle):</p>" + anim)
    return out


#: Published breaststroke kick values shown beside the optimal kick (anatomical signs:
#: flexion, abduction, internal rotation, dorsiflexion, eversion positive). Each source
#: is listed in data/README.md ("Published breaststroke kick ranges").
KICK_LITERATURE = (
    ("knee_flexion", "max", "135–140° at the end of the recovery (thigh–shank angle "
     "40–45°)", "coaching texts (englj.com, womendesports.com)"),
    ("hip_flexion", "max", "40–50° at the end of the recovery (thigh–trunk angle "
     "130–140°)", "coaching texts (englj.com, womendesports.com)"),
    ("hip_abduction", "max", "< 37° or > 42° at kick initiation associated with more knee "
     "injury (21 swimmers)", "Vizsolyi et al. 1987, Am J Sports Med 15:63 (secondary)"),
    ("hip_internal_rotation", "max", "20–45° at the catch",
     "3-D literature (Seifert, Olstad, Czabanski), primary source not verified"),
    ("ankle_dorsiflexion", "max", "10–25° in the push; plantarflexion 40–60° at the "
     "finish", "3-D literature (Seifert, Olstad, Czabanski), primary source not verified"),
    ("subtalar_eversion", "max", "15–25°",
     "3-D literature (Seifert, Olstad, Czabanski), primary source not verified"),
)
_GUIGNARD = {"push": 27.0, "glide": 41.0, "recovery": 32.0}


def kick_phases(pct: np.ndarray, knee: np.ndarray, threshold: float = 0.1
                ) -> dict[str, float]:
    """Push, glide and recovery shares (% of the cycle) from the knee flexion over one
    cycle: "extended" where the knee is within ``threshold`` of its range above its
    minimum (the glide), recovery from leaving it to the peak flexion, push from the
    peak back to extended (the phases of Guignard et al. 2015, IJSPP 10:1061)."""
    s = np.linspace(0, 100, 2001)[:-1]
    k = np.interp(s, pct, knee, period=100.0)
    lo, hi = k.min(), k.max()
    ext = k <= lo + threshold * (hi - lo)
    ipk = int(np.argmax(k))
    # walk from the peak forwards (push) and backwards (recovery) until extended
    n = s.size
    push = next((j for j in range(1, n) if ext[(ipk + j) % n]), n)
    rec = next((j for j in range(1, n) if ext[(ipk - j) % n]), n)
    f = 100.0 / n
    return {"push": push * f, "recovery": rec * f, "glide": 100.0 - (push + rec) * f}


def _anatomical(r: Result, angle: str) -> np.ndarray | None:
    stem, sign = COORDINATE_MAP[angle]
    c = f"{stem}_r"
    if "q" not in r.series or c not in r.series["q"].labels:
        return None
    return sign * np.degrees(r.series["q"].column(c))


def _reference_anatomical(r: Result, angle: str) -> np.ndarray | None:
    stem, sign = COORDINATE_MAP[angle]
    ref = r.series.get("tracking_reference")
    c = f"{stem}_r"
    if ref is None or c not in ref.labels:
        return None
    return sign * np.degrees(ref.column(c))


def section_optimal_kick(results: Sequence[Result], figs: Figures) -> str | None:
    """The optimal kick (a predictive kick result): speed, cycle time, effort, peak
    activation, reserve share per joint, joint ranges beside the default kick and the
    literature, the phases' timing, and which segments propel."""
    rs = [r for r in results if r.kind == "kick_predictive" and r.time.size
          and "fluid/Fx" in r.series]
    if not rs:
        return None
    import matplotlib.pyplot as plt

    parts = ["<h2>The optimal kick</h2>"]
    for r in rs:
        prob = dict((r.solver or {}).get("problem", {}) or {}) \
            if hasattr(r.solver, "get") else {}
        obj = prob.get("objective", "min_effort")
        sc = r.scalars
        rows = [[label, _fmt(sc[key][0]) if key in sc else "—"] for key, label in (
            ("mean_speed", "mean speed (m/s)"), ("cycle_time", "cycle time (s)"),
            ("effort", "effort ∫(Σe² + Σρ² + Σc²)"),
            ("peak_activation", "peak activation"),
            ("reserve_ratio_max", "reserve RMS / net moment RMS, worst joint"),
            ("forward/mean_speed", "forward simulation of the joint motion: mean speed "
                                   "(m/s)"),
            ("forward/speed_difference_relative",
             "forward simulation vs optimiser, relative"),
            ("max_foot_outward_deg", "feet turned out, largest (deg)"),
            ("min_foot_outward_in_window_deg", "feet turned out, least in the rule's "
                                               "window (deg)"),
            ("mirror_residual_ratio_max", "mirror: left-leg equilibrium not enforced, "
                                          "RMS / net moment, worst joint"))]
        for key in sorted(k for k in sc if k.startswith("reserve_ratio/")):
            rows.append([f"  reserve share {key.split('/', 1)[1]}", _fmt(sc[key][0])])
        parts.append(f"<h3>{html.escape(r.name)} (objective {html.escape(str(obj))}, "
                     f"symmetry {html.escape(str(prob.get('symmetry', 'none')))})</h3>")
        parts.append(_table(rows, ["quantity", "value"]))
        # joint ranges
        jrows = []
        for angle, _, text, src in KICK_LITERATURE:
            a, b = _anatomical(r, angle), _reference_anatomical(r, angle)
            jrows.append([angle.replace("_", " "),
                          "—" if a is None else f"{a.min():.1f} … {a.max():.1f}",
                          "—" if b is None else f"{b.min():.1f} … {b.max():.1f}",
                          html.escape(text), html.escape(src)])
        parts.append("<p>Right-leg joint ranges (deg, anatomical signs) of the optimal "
                     "kick beside the default kick (the key-point curves at the same "
                     "phase) and published values:</p>")
        parts.append(_table(jrows, ["angle", "optimal kick", "default kick", "published",
                                    "source"]))
        pct = _cycle_percent(r)
        knee = _anatomical(r, "knee_flexion")
        if knee is not None:
            ph = kick_phases(pct, knee)
            parts.append(_table([[k, f"{ph[k]:.1f}", f"{_GUIGNARD[k]:.0f}"]
                                 for k in ("recovery", "push", "glide")],
                                ["phase (from the knee angle)", "optimal kick (% cycle)",
                                 "Guignard et al. 2015 (% kick)"]))
        # thrust per segment
        Fx = r.series["fluid/Fx"]
        t = r.time
        T = sc.get("cycle_time", (float(t[-1] - t[0]) or 1.0, "s"))[0]
        groups = {}
        for j, seg in enumerate(Fx.labels):
            g = seg.replace("right_", "").replace("left_", "")
            groups[g] = groups.get(g, 0.0) + float(np.mean(Fx.values[:, j]))
        names = list(groups)
        fig, ax = _figure(7.0, 3.2)
        ax.bar(range(len(names)), [groups[n] for n in names], color="C0")
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(names, rotation=60, fontsize=7, ha="right")
        ax.set_ylabel("mean force along x (N)")
        ax.axhline(0, color="k", lw=0.5)
        ax.grid(alpha=0.3)
        parts.append(figs.add(fig, f"thrust_per_segment_{r.name}",
                              "Mean fluid force per segment along the swimming direction "
                              f"over the cycle (both sides summed; T = {T:.3g} s): "
                              "positive propels, negative is drag"))
        fig, axes = plt.subplots(2, 3, figsize=(11.0, 5.0), sharex=True)
        for ax, (angle, *_r) in zip(axes.ravel(), KICK_LITERATURE):
            a, b = _anatomical(r, angle), _reference_anatomical(r, angle)
            if a is not None:
                ax.plot(pct, a, "C0", label="optimal kick")
            if b is not None:
                ax.plot(pct, b, "k--", lw=1, label="default kick")
            ax.set_title(angle.replace("_", " "), fontsize=9)
            ax.grid(alpha=0.3)
        for ax in axes[1]:
            ax.set_xlabel("% cycle")
        axes[0, 0].legend(fontsize=7)
        parts.append(figs.add(fig, f"optimal_kick_angles_{r.name}",
                              "Right-leg joint angles (anatomical signs, deg) of the "
                              "optimal kick and the default kick"))
    return "".join(parts)


SECTIONS: list[Callable[[Sequence[Result], Figures], str | None]] = [
    section_glide,
    section_seed,
    section_crawl,
    section_fins,
    section_dynamic,
    section_optimal_kick,
    section_swimming,
    section_fluid,
    section_joints,
    section_capacity,
    section_moment_sources,
    section_suit,
    section_recovery_timing,
    section_passive,
    section_activations,
    section_animation,
    section_scalars,
    section_provenance,
]

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1000px;margin:2em auto;padding:0 1em;
color:#222}h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;
margin-top:2em}table{border-collapse:collapse;font-size:.85em;margin:.5em 0}
td,th{border:1px solid #ddd;padding:.2em .5em;text-align:left}th{background:#f4f4f4}
figure{margin:1em 0}figure svg{max-width:100%;height:auto}figcaption{font-size:.85em;
color:#555}pre{background:#f8f8f8;padding:.5em;overflow:auto;font-size:.8em}
"""


#: Series without which a kind's section cannot be drawn (other sections skip what is
#: absent); a stored result lacking them is damaged.
_REQUIRED_SERIES = {"glide_drag": ("speed", "drag")}


def write_report(paths: Sequence[str | Path], out: str | Path, *,
                 jobs: int | None = None) -> Path:
    """Build the HTML report of the stored results ``paths`` into ``out``.

    ``jobs``: processes rendering the figures (:class:`Figures`; default
    :func:`report_jobs`); the report is the same for any value."""
    # before any work: a report that cannot be written must leave no figures/ behind
    out = check_output_file(out, where="--out")
    check_output_dir(out.parent, dirs=("figures",), where="--out")
    if any(Path(p).resolve() == out.resolve() for p in paths):
        raise ConfigError(f"{out} is also an input", where="--out",
                          hint="the report would overwrite the result it reads")
    results = [Result.load(p) for p in paths]
    for p, r in zip(paths, results):
        missing = [k for k in _REQUIRED_SERIES.get(r.kind, ()) if k not in r.series]
        if missing:
            raise FileFormatError(f"a {r.kind} result without the series {missing}",
                                  where=f"{p}:/series", expected="a file written by swimopt")
    figs = Figures(out.parent / "figures", jobs=report_jobs() if jobs is None else jobs)
    try:
        body = [s(results, figs) for s in SECTIONS]
    except BaseException:
        figs.abort()
        raise
    title = ", ".join(r.name for r in results)
    doc = figs.finish("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
                      f"<title>swimopt report: {html.escape(title)}</title>"
                      f"<style>{_CSS}</style></head><body>"
                      f"<h1>swimopt report: {html.escape(title)}</h1>"
                      + "\n".join(b for b in body if b) + "</body></html>")
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        tmp.write_text(doc, encoding="utf-8")
    return out
