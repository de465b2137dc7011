"""Benchmark of the forward swimming simulation (SWUM mode).

Run: ``/work/venv/bin/python benchmarks/bench_swimming.py [PROJECT_DIR]``. Target (issue
#5): 5 cycles of the default kick in <= 5 s. Two cases, each timed in stages (building the
casadi functions happens once per model; integration = 5 cycles x 72 RK4 steps = 1440
right-hand-side evaluations; outputs = derived quantities on the step grid):

1. the default breaststroke kick (swimopt.kick, cycle 1.2 s, legs only, arms overhead in
   the glide pose) on the shipped swimmer model (data/models/swimmer), multibody route
   (base rows of the model's inverse dynamics with the SWUM wrenches);
2. the Swumsuit ``standard_crawl`` sample (default: from the shared folder), 6x6 route.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from swimopt.shared import shared_dir


def kick():
    import numpy as np

    from swimopt import swimming as sw
    from swimopt.kick import breaststroke_kick
    from swimopt.swimmer import glide_pose, load_swimmer

    t0 = time.perf_counter()
    model, swum = load_swimmer()
    skel = model.skeleton
    q0, _ = glide_pose(skel, swum, depth=0.3)
    t1 = time.perf_counter()
    base = ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty",
            "pelvis_tz")
    mbs = sw.MultibodySwimmer(skel, swum, base=base)
    motion = sw.kick_motion(skel, q0, breaststroke_kick(1.2))
    t2 = time.perf_counter()
    qd0 = np.zeros(6)
    qd0[3] = 1.0
    r = sw.simulate_multibody(mbs, motion, 1.2, 5, 72, q0[mbs.base_index], qd0)
    t3 = time.perf_counter()
    print(f"default kick on the swimmer ({len(skel.coordinates)} coordinates, "
          f"{len(skel.bodies)} bodies), 5 cycles x 72 RK4 steps:")
    print(f"  load model + glide pose {t1 - t0:.2f} s; build functions {t2 - t1:.2f} s; "
          f"simulate (integrate + outputs) {t3 - t2:.2f} s (target 5 s)")
    print("  mean speed per cycle (m/s):",
          " ".join(f"{c['mean_speed_m_s']:.4f}" for c in r["cycles"]),
          f"; efficiency {r['cycles'][-1]['efficiency']:.3f}")


def crawl(folder):
    from swimopt import swimming as sw
    from swimopt.swumsuit import read_project

    t0 = time.perf_counter()
    project = read_project(folder)
    inp = sw.inputs_from_project(project, cycles=5)
    t1 = time.perf_counter()
    model = sw._Model(inp)
    t2 = time.perf_counter()
    sim = sw.simulate(inp, _model=model)
    t3 = time.perf_counter()
    print(f"Swumsuit {folder.name}, 5 cycles x {inp.steps_per_cycle} RK4 steps "
          f"({sim.stats['rhs_evaluations']} RHS evaluations):")
    print(f"  read {t1 - t0:.2f} s; build functions {t2 - t1:.2f} s; integrate "
          f"{sim.stats['integration_s']:.2f} s "
          f"({1e6 * sim.stats['integration_s'] / sim.stats['rhs_evaluations']:.0f} us per "
          f"RHS); outputs {sim.stats['wall_time_s'] - sim.stats['integration_s']:.2f} s; "
          f"total {t3 - t0:.2f} s")
    print("  mean speed per cycle (m/s):",
          " ".join(f"{c['mean_speed_m_s']:.4f}" for c in sim.cycles))


def main(argv):
    kick()
    crawl(Path(argv[0]) if argv else shared_dir() / "data/swumsuit/standard_crawl")


if __name__ == "__main__":
    main(sys.argv[1:])
