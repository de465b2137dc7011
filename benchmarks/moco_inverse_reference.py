"""OpenSim 4.6 MocoInverse on Gait2392 subject01 walking, the ``swimopt inverse`` reference.

Runnable alone (it imports opensim, so never casadi)::

    python benchmarks/moco_inverse_reference.py --out /tmp/moco_ref [--t0 0.6 --t1 1.6]
        [--mesh-interval 0.02] [--lowpass 6] [--model M.osim --ik IK.mot --grf GRF.xml]

Set-up (issue #6 acceptance (a); exampleMocoInverse.py without the residuals and the
mtp weld): the model is ``subject01_simbody.osim`` passed through
``ModOpReplaceMusclesWithDeGrooteFregly2016`` and ``ModOpIgnoreTendonCompliance`` and
printed to ``OUT/model_dgf.osim`` (the file ``swimopt inverse`` reads; outside the timed
section). MocoInverse then gets that model with ``ModOpAddExternalLoads(GRF)``,
``ModOpIgnorePassiveFiberForcesDGF``, ``ModOpScaleActiveFiberForceCurveWidthDGF(1.5)``
and ``ModOpAddReserves(1.0)``; kinematics: the IK file with ``TabOpLowPassFilter(6)``
and ``TabOpUseAbsoluteStateNames``; 0.6-1.6 s; mesh interval 0.02 s; every other
setting MocoInverse's default (tolerances 1e-3, limited-memory Hessian, finite
differences, Hermite-Simpson with free midpoint controls).

OUT receives ``model_dgf.osim``, ``moco_solution.sto`` (MocoTrajectory: states,
controls), ``activations.sto`` and ``excitations.sto`` (one column per muscle /
reserve, short names), ``timing.json`` (objective, status, iterations, solver
duration, the wall time of ``MocoInverse.solve()`` and of the whole script, problem
size), and the Moco log ``moco.log``.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

T_START = time.perf_counter()

import opensim as osim  # noqa: E402  (timed: part of what a user waits for)

HERE = Path(__file__).resolve().parent
DEFAULT_DIR = Path("/work/shared/data/opensim-models/Pipelines/Gait2392_Simbody")


def _vec(v):
    """A SimTK Vector / VectorView as a list of floats."""
    if hasattr(v, "to_numpy"):
        return [float(x) for x in v.to_numpy()]
    return [float(v[i]) for i in range(v.size())]


def write_tables(sol, out: Path) -> None:
    """``activations.sto`` and ``excitations.sto`` with short column names (muscle and
    reserve names) from a MocoTrajectory / MocoSolution."""
    time_col = _vec(sol.getTime())
    states = [n for n in sol.getStateNames() if n.endswith("/activation")]
    controls = list(sol.getControlNames())

    def write(path, names, getter, short):
        cols = [_vec(getter(n)) for n in names]
        labels = [short(n) for n in names]
        with open(path, "w") as fh:
            fh.write(f"{path.stem}\nversion=1\nnRows={len(time_col)}\n"
                     f"nColumns={len(labels) + 1}\ninDegrees=no\nendheader\n")
            fh.write("time\t" + "\t".join(labels) + "\n")
            for i, t in enumerate(time_col):
                fh.write(f"{t:.16g}\t" + "\t".join(f"{c[i]:.16g}" for c in cols) + "\n")

    write(out / "activations.sto", states, sol.getState, lambda n: n.split("/")[-2])
    write(out / "excitations.sto", controls, sol.getControl, lambda n: n.split("/")[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--model", default=str(DEFAULT_DIR / "OutputReference" /
                                           "subject01_simbody.osim"))
    ap.add_argument("--ik", default=str(DEFAULT_DIR / "subject01_walk1_ik.mot"))
    ap.add_argument("--grf", default=str(DEFAULT_DIR / "subject01_walk1_grf.xml"))
    ap.add_argument("--t0", type=float, default=0.6)
    ap.add_argument("--t1", type=float, default=1.6)
    ap.add_argument("--mesh-interval", type=float, default=0.02)
    ap.add_argument("--lowpass", type=float, default=6.0)
    ap.add_argument("--width-scale", type=float, default=1.5)
    ap.add_argument("--reserves", type=float, default=1.0)
    ap.add_argument("--tolerance", type=float, default=None,
                    help="convergence and constraint tolerance (MocoInverse: 1e-3)")
    ap.add_argument("--tables-only", action="store_true",
                    help="only rewrite the short-named tables from OUT/moco_solution.sto")
    args = ap.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.tables_only:
        write_tables(osim.MocoTrajectory(str(out / "moco_solution.sto")), out)
        return 0
    log = out / "moco.log"
    osim.Logger.removeFileSink()
    osim.Logger.addFileSink(str(log))

    # -- the converted model, shared with swimopt (not timed) ----------------------
    mp = osim.ModelProcessor(args.model)
    mp.append(osim.ModOpReplaceMusclesWithDeGrooteFregly2016())
    mp.append(osim.ModOpIgnoreTendonCompliance())
    model_dgf = mp.process()
    model_path = out / "model_dgf.osim"
    model_dgf.printToXML(str(model_path))

    # -- MocoInverse (timed) -------------------------------------------------------
    t_a = time.perf_counter()
    inverse = osim.MocoInverse()
    mp2 = osim.ModelProcessor(str(model_path))
    mp2.append(osim.ModOpAddExternalLoads(str(Path(args.grf).resolve())))
    mp2.append(osim.ModOpIgnorePassiveFiberForcesDGF())
    mp2.append(osim.ModOpScaleActiveFiberForceCurveWidthDGF(args.width_scale))
    mp2.append(osim.ModOpAddReserves(args.reserves))
    inverse.setModel(mp2)
    tp = osim.TableProcessor(str(Path(args.ik).resolve()))
    tp.append(osim.TabOpLowPassFilter(args.lowpass))
    tp.append(osim.TabOpUseAbsoluteStateNames())
    inverse.setKinematics(tp)
    inverse.set_initial_time(args.t0)
    inverse.set_final_time(args.t1)
    inverse.set_mesh_interval(args.mesh_interval)
    inverse.set_kinematics_allow_extra_columns(True)
    if args.tolerance is not None:
        inverse.set_convergence_tolerance(args.tolerance)
        inverse.set_constraint_tolerance(args.tolerance)
    solution = inverse.solve()
    t_b = time.perf_counter()
    sol = solution.getMocoSolution()
    sol.write(str(out / "moco_solution.sto"))

    write_tables(sol, out)
    info = {
        "objective": sol.getObjective(),
        "status": sol.getStatus(),
        "success": bool(sol.success()),
        "iterations": sol.getNumIterations(),
        "solver_duration_s": sol.getSolverDuration(),
        "solve_wall_time_s": t_b - t_a,
        "script_wall_time_s": time.perf_counter() - T_START,
        # Ipopt prints the problem size on stdout (not in the Moco log): the
        # benchmark reads it from there
        "n_variables": None,
        "n_times": sol.getNumTimes(),
        "t0": float(_vec(sol.getTime())[0]), "t1": float(_vec(sol.getTime())[-1]),
        "model_dgf": str(model_path),
        "opensim_version": osim.GetVersion(),
        "settings": vars(args),
    }
    (out / "timing.json").write_text(json.dumps(info, indent=1))
    print(json.dumps(info))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
