"""``swimopt run PROBLEM.toml [--out DIR]``: solve a problem file, store, report.

Writes ``DIR/solution.h5`` atomically (default DIR: ``results/<problem name>/``), then
``DIR/report.html`` and ``DIR/figures/``. A failed or interrupted run leaves earlier
results in DIR intact.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

__all__ = ["register"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="solve a problem file and write its result and report",
        description="Solve PROBLEM.toml, write DIR/solution.h5 (atomically) and "
        "DIR/report.html. DIR defaults to results/<problem name>/.")
    p.add_argument("problem", metavar="PROBLEM.toml")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: results/<problem name>/)")
    p.add_argument("--no-report", action="store_true", help="skip the HTML report")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from ..problem import load_problem, run_problem

    t0 = time.perf_counter()
    problem = load_problem(args.problem)
    out = Path(args.out) if args.out else Path("results") / problem.name
    quiet = args.json

    def progress(msg: str) -> None:
        if not quiet:
            print(f"[{problem.name}] {msg}", file=sys.stderr, flush=True)

    progress(f"{problem.kind}: {problem.description or problem.name}")
    result = run_problem(problem, progress)
    h5 = result.save(out / "solution.h5")
    progress(f"result written to {h5}")
    report = None
    if not args.no_report:
        from ..report import write_report

        report = write_report([h5], out / "report.html")
        progress(f"report written to {report}")
    summary = {"problem": problem.name, "kind": problem.kind, "solution": str(h5),
               "report": str(report) if report else None,
               "wall_time_s": time.perf_counter() - t0,
               "scalars": {k: v[0] for k, v in result.scalars.items()}}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"done in {summary['wall_time_s']:.1f} s; report: {report or '(skipped)'}")
    return 0
