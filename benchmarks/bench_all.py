"""Every row of issue 15's speed table in one run, one table:
``python benchmarks/bench_all.py [--quick] [--only ROWS] [--out DIR]``.

Rows (``--only`` takes a comma-separated subset of these names):

main
    ``swimopt run problems/breaststroke_kick.toml`` as a fresh process, the whole
    command (empty compiled-function cache); target 20 s.
report
    ``write_report`` of the main job's result (of the committed
    ``results/breaststroke_kick`` when ``main`` is not run), in this process after one
    untimed warm-up report (matplotlib's import and font cache); target 3 s.
so
    ``swimopt so`` on subject01 against OpenSim's StaticOptimization timed in the same
    run (:func:`bench_so.measure`): the first command with an empty cache (target:
    OpenSim / swimopt >= 3) and warm (>= 10).
inverse
    ``swimopt inverse`` against MocoInverse timed in the same run (``bench_inverse``'s
    ``main``, its JSON record); target MocoInverse / swimopt >= 30. ``--quick`` skips
    MocoInverse (~100 s) and takes its recorded time (:data:`RECORDED_MOCO_S`, marked
    "recorded" in the table); it then needs ``--moco-dir``, a finished
    ``bench_inverse`` MocoInverse folder (for the converted model_dgf.osim).
tracking, predictive
    The 50-interval kick collocations (``bench_kick.run``; the predictive one starts
    from the tracking solution, as bench_kick does): time, iterations, time per
    iteration and the split between function evaluations and Ipopt itself; targets
    10 s and 60 s (90 s acceptable); the ratio column is time / target (<= 1 meets it).
    Both build their dynamics first (model, surrogates, reference: not timed).

The machine is shared (the load average is printed): compare ratios measured in the
same run, not absolute seconds across runs. A JSON record goes to ``OUT/bench_all.json``.

Notes on the kick rows (measured 2026-12-21 on the 2-core machine at load average 7-11,
i.e. 4-5 processes per core: wall times are inflated ~4x, the CPU times are the figures
to compare):

- Start: ``--only tracking,predictive``: tracking 79.9 s, 27 iterations, 2.42 s/it
  (functions 37.0 s, Ipopt 28.5 s, build 11.3 s); predictive 1908 s, 158 iterations
  (functions 634 s, Ipopt 1260 s).
- Where a tracking iteration's CPU goes (first 5 iterations): point functions 1.8 s
  (point Hessian 4.06 M SX instructions, ~18 ms per point in the virtual machine;
  point Jacobian 2.13 M, ~9.5 ms), Ipopt itself 1.2 s (MUMPS with PORD; the first
  iterations correct the inertia, lg(rg) -4 to -5, i.e. factorise more than once;
  Ipopt's timing statistics: ComputeSearchDirection 1.0 s CPU per iteration, the
  symbolic analysis 0.7 s once).
- MUMPS orderings, Ipopt CPU per iteration, same NLP: PORD (4, kept) 1.19 s, METIS (5)
  1.91 s, AMD (0) 7.86 s, QAMD (6) 10.4 s.
- Compiling the point derivatives: the swimmer's inverse dynamics alone (70 k
  instructions) took 47 s in gcc -O0 here and then ran 3.7x faster than the virtual
  machine; its Jacobian (1.57 M) and Hessian (3.21 M) and the muscles' Hessian (1.18 M)
  are out of gcc's reach on this machine, so they stay interpreted.
- Caching the symbolic point derivatives on disk (``codegen.cached_function``): building
  them costs 9.7 s CPU, loading the serialised Hessian and Jacobian 13.6 s: not kept.
- casadi's common-subexpression elimination (``cse``) on the point Hessian: 7.5 % fewer
  instructions for 33-40 s of building, no faster per call: not kept.
- kick_ocp's Fourier fits of the tracked angles: one least-squares solve for all 39
  instead of one each (~0.1 s each at two BLAS threads, 0.5 s under load),
  bit-identical coefficients: kept.

Notes of 2026-12-22 (idle 2-core machine unless said; the table of the start and the end
is in the README's Benchmarks section):

- Start (idle, this script): main 44.0 s, report 4.16 s, so first 9.22 s / warm 8.09 s
  against OpenSim 14.2 s (1.5x / 1.8x), inverse 7.62 s against MocoInverse 122.5 s
  (16.1x), tracking 50.7 s (27 it), predictive 292 s (130 it; Ipopt itself 169 s wall).
- ``swimopt so``'s 9 s were 7.8 s of joint-capacity LPs (3187 ``linprog`` calls, 3/4 of
  each scipy's per-call overhead): stacked block-diagonally (swimopt.optim.capacity),
  the same reserves and envelopes (main job within 1.6e-11 N m, subject01 within
  2.3e-7 N m of up to 460 N m) in 0.3-0.7 s; so first 2.4-2.8 s.
- The swimmer's cold muscle-geometry build: one cylinder kernel per shape with the
  radius and length as inputs (swimopt.physics.paths), bitwise the same functions,
  39 -> 24 s (loaded). Its cache write (serialise + zlib) costs ~5 s of what remains.
- The main job's muscle geometry stays geometric: each gastrocnemius length holds 217
  two-wrap kernel calls, and their adjoints are ~87 % of ~100 M instructions per frame
  (0.26 s a frame). The path surrogates would take it to 0.1 s for all 60 frames, but
  they are not accurate over this motion: moment arms differ by up to 10.7 mm
  (gaslat_r at the knee, 13.1 mm geometric vs 2.4 mm, at a wrap transition), RMS 0.15
  mm, lengths by up to 1.6 mm.
- Report: each figure drawn once per format at its tight box and PNG at zlib level 1:
  4.0-4.2 -> 3.5-3.6 s in one process; its figures rendered in forked processes on the
  idle CPUs (report_jobs): 2.3-2.6 s with two.
- Kick rows run with one BLAS thread, as the commands do (swimopt.core.threads; the
  first version of this set it for the whole script, and MocoInverse, inheriting it,
  took 368 s instead of 122 s in a run where the machine was also slower: that run's
  inverse ratio, 25.8x, is not comparable). With
  OpenBLAS's default two threads (the start's row) Ipopt's CPU time was twice its wall
  time: tracking 32.2 s CPU / 16.7 s wall, predictive 334 / 169 s; with one thread
  33.5 / 33.5 s and 190 / 190 s, in a run where everything (the NLP build too) took
  ~2x longer, so whether MUMPS's BLAS threads pay for the kick's larger fronts (they
  do not for so and inverse) needs a run on a steady machine.
- Ipopt/MUMPS options measured on the predictive row (loaded machine) and not kept:
  ``mumps_permuting_scaling 0`` cuts Ipopt's own time from 2.8 to 1.2 s per iteration
  (121 against 130 iterations) but ends in another local optimum (objective +1.8 %);
  with ``mu_init 1e-3, bound_push = bound_frac = 1e-6`` as well, 115 iterations and +3.7 %.
  Adopting either means re-solving every committed predictive result. SPRAL instead of
  MUMPS: tracking's Ipopt time 261 s against 16.7 s. ``swimopt inverse``: permuting
  scaling off, ``mu_init`` 1e-3 or 1e-4, adaptive mu: 24-34 iterations, no faster; its
  time is MUMPS on the per-point equilibrium rows (0.18 s CPU per iteration in
  ComputeSearchDirection).
- gcc on the kick's point functions: the residual (162 k instructions, 3.9 MB of C)
  compiles in 19 s at -O0 (loaded); the Jacobian (2.1 M, 56 MB) and Hessian (4.1 M,
  106 MB) are out of reach on a first run.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tests"))

ROWS = ("main", "report", "so", "inverse", "tracking", "predictive")
#: MocoInverse.solve() wall time measured on this machine when quiet (issue 15), s
RECORDED_MOCO_S = 101.0


def _main_job(out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), SWIMOPT_CACHE=str(out / "cache"))
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "swimopt", "run",
                        str(ROOT / "problems" / "breaststroke_kick.toml"),
                        "--out", str(out / "main")], capture_output=True, text=True,
                       env=env, cwd=str(ROOT))
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-2000:])
    return {"time": wall, "target": "<= 20 s", "ok": wall <= 20.0}


def _report(h5: Path, out: Path) -> dict:
    from swimopt.results.report import report_jobs, write_report

    write_report([h5], out / "warmup" / "report.html", jobs=1)
    jobs = report_jobs()          # what a command would choose now
    t = time.perf_counter()
    write_report([h5], out / "report" / "report.html", jobs=jobs)
    wall = time.perf_counter() - t
    t = time.perf_counter()
    write_report([h5], out / "report_serial" / "report.html", jobs=1)
    serial = time.perf_counter() - t
    return {"time": wall, "target": "<= 3 s", "ok": wall <= 3.0,
            "detail": f"{jobs} rendering process(es); in this process alone {serial:.2f} s"}


def _so() -> list[dict]:
    import bench_so

    r = bench_so.measure()
    if r is None:
        raise RuntimeError("the shared folder is absent (set SWIMOPT_SHARED)")
    first, warm, peer = r["first"], r["cold"], r["t_osim"]
    return [{"row": "so (first, empty cache)", "time": first, "peer": peer,
             "peer_name": "OpenSim SO", "ratio": peer / first, "target": ">= 3x",
             "ok": peer / first >= 3},
            {"row": "so (warm)", "time": warm, "peer": peer, "peer_name": "OpenSim SO",
             "ratio": peer / warm, "target": ">= 10x", "ok": peer / warm >= 10}]


def _inverse(out: Path, quick: bool, moco_dir: str | None) -> dict:
    import bench_inverse

    args = ["--out", str(out / "inverse")]
    if quick:
        if not moco_dir:
            raise RuntimeError("--quick needs --moco-dir (a finished bench_inverse "
                               "MocoInverse folder holding model_dgf.osim)")
        args += ["--skip-moco", moco_dir]
    # a fresh cache: the whole first command
    old = os.environ.get("SWIMOPT_CACHE")
    os.environ["SWIMOPT_CACHE"] = str(out / "inverse_cache")
    try:
        if bench_inverse.main(args) != 0:
            raise RuntimeError("bench_inverse failed")
    finally:
        if old is None:
            os.environ.pop("SWIMOPT_CACHE")
        else:
            os.environ["SWIMOPT_CACHE"] = old
    rec = json.loads((out / "inverse" / "bench_inverse.json").read_text())
    ours = rec["swimopt"]["command_wall_s"]
    peer = RECORDED_MOCO_S if quick else rec["moco"]["solve_wall_s"]
    return {"time": ours, "peer": peer, "peer_name": "MocoInverse" +
            (" (recorded)" if quick else ""), "ratio": peer / ours, "target": ">= 30x",
            "ok": peer / ours >= 30,
            "detail": f"{rec['swimopt']['iterations']} it, "
                      f"{rec['swimopt']['time_per_iteration_s']:.3f} s/it"}


def _kicks(which: set) -> list[dict]:
    # the commands' one BLAS thread (swimopt.core.threads) for the in-process kick rows,
    # as `swimopt run` has it; casadi's OpenBLAS loads with Ipopt, at the first solve
    # below, and reads the variables then. Not set for the whole script: the peers'
    # subprocesses (OpenSim, MocoInverse) run with their own threads.
    from swimopt.core.threads import BLAS_THREAD_VARIABLES

    for var in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(var, "1")
    import bench_kick
    from swimopt.swimming import dynamic as D
    from swimopt.model.load import load_model

    model = load_model("swimmer")
    dyn = D.swimmer_dynamics(model)
    ref = D.kick_reference_trajectory(model)
    rows = []

    def row(name, ks, wall, target, acceptable=None):
        t, st = ks.timings, ks.solution.stats
        it = max(ks.solution.iterations, 1)
        # Ipopt's own CPU-time split (t_proc_*: both threads of the point maps counted),
        # steadier than wall time on a shared machine
        fun_cpu = sum(float(v) for k, v in st.items() if k.startswith("t_proc_nlp_"))
        ipopt_cpu = float(st.get("t_proc_total", 0.0)) - fun_cpu
        ok = wall <= target or (acceptable is not None and wall <= acceptable)
        return {"row": name, "time": wall, "target": f"<= {target:g} s",
                "ratio": wall / target, "ratio_name": "time / target", "ok": ok,
                "detail": f"{ks.solution.iterations} it, {t['per_iteration_s']:.2f} s/it; "
                          f"wall: functions {t['function_evaluations_s']:.1f} s, Ipopt "
                          f"{t['ipopt_internal_s']:.1f} s, build {t['build_s']:.1f} s; "
                          f"CPU: functions {fun_cpu:.1f} s ({fun_cpu / it:.2f} s/it), "
                          f"Ipopt {ipopt_cpu:.1f} s ({ipopt_cpu / it:.3f} s/it)"
                          + (f"; acceptable <= {acceptable:g} s" if acceptable else "")}

    kb, wb, _ = bench_kick.run(dyn, ref, D.KickProblem(kind="tracking", mesh_intervals=50))
    if "tracking" in which:
        rows.append(row("kick tracking (50)", kb, wb, 10.0))
    if "predictive" in which:
        guess = D.guess_from_result(D.kick_result(kb, "tracking"))
        kc, wc, _ = bench_kick.run(dyn, ref, D.KickProblem(kind="predictive",
                                                           mesh_intervals=50), guess)
        rows.append(row("predictive kick (50)", kc, wc, 60.0, 90.0))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="skip MocoInverse (use its recorded time; needs --moco-dir)")
    ap.add_argument("--moco-dir", default=None, metavar="DIR")
    ap.add_argument("--only", default=",".join(ROWS),
                    help=f"comma-separated subset of {','.join(ROWS)}")
    ap.add_argument("--out", default=None, help="work folder (default: a temp dir)")
    a = ap.parse_args(argv)
    which = {w.strip() for w in a.only.split(",") if w.strip()}
    unknown = which - set(ROWS)
    if unknown:
        ap.error(f"unknown rows {sorted(unknown)}; choose from {','.join(ROWS)}")
    out = Path(a.out or tempfile.mkdtemp(prefix="bench_all_"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"load average {os.getloadavg()}, {os.cpu_count()} cores; work folder {out}")
    rows = []

    def add(name, fn):
        try:
            r = fn()
        except Exception as exc:          # one failing row must not hide the others
            rows.append({"row": name, "error": str(exc)[:300]})
            return
        for x in (r if isinstance(r, list) else [r]):
            rows.append({"row": name, **x})

    if "main" in which:
        add("main job", lambda: _main_job(out))
    if "report" in which:
        h5 = out / "main" / "solution.h5"
        if not h5.exists():
            h5 = ROOT / "results" / "breaststroke_kick" / "solution.h5"
        add("report writing", lambda: _report(h5, out))
    if "so" in which:
        add("so", _so)
    if "inverse" in which:
        add("swimopt inverse (first)", lambda: _inverse(out, a.quick, a.moco_dir))
    if which & {"tracking", "predictive"}:
        add("kick", lambda: _kicks(which))

    head = f"{'work':34s} {'time s':>8s} {'target':>8s} {'peer':>24s} {'ratio':>7s}  ok"
    print("\n" + head + "\n" + "-" * len(head))
    for r in rows:
        if "error" in r:
            print(f"{r['row']:34s} error: {r['error']}")
            continue
        peer = (f"{r['peer_name']} {r['peer']:.1f}" if r.get("peer") is not None else "-")
        ratio = f"{r['ratio']:.1f}x" if r.get("ratio") is not None else "-"
        print(f"{r['row']:34s} {r['time']:8.2f} {r['target']:>8s} {peer:>24s} "
              f"{ratio:>7s}  {'yes' if r['ok'] else 'no'}")
        if r.get("detail"):
            print(f"{'':34s}   {r['detail']}")
    (out / "bench_all.json").write_text(json.dumps(rows, indent=1, default=float))
    print(f"\nload average at the end {os.getloadavg()}")
    print(f"record: {out / 'bench_all.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
