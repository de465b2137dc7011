"""Benchmark of the whole-body SWUM function (issue #2): ``python benchmarks/bench_swum.py``.

Times, for the default body (seed subject, 21 segments x 10 slices, smooth mode), one
evaluation of the fluid wrenches and one evaluation of the wrenches plus their Jacobian
with respect to every input, and prints the ratio against the targets (50 us, 500 us).

Two figures per case: "call" = one Function call from Python (includes the Python/CasADi
call overhead, about 10-20 us), and "batched" = the per-evaluation cost inside
``Function.map(N)`` (the cost an optimisation problem sees when CasADi evaluates the
function itself). The target applies to the batched figure. ``--jit`` adds the same
functions JIT-compiled with gcc -O2 (about a minute of compilation).
"""
from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np

from swimopt.body import load_body
from swimopt.swum import FluidCoefficients, body_wrench_function

TARGET_F_US, TARGET_J_US = 50.0, 500.0


def _random_inputs(rng, n, batch=1):
    Rs = []
    for _ in range(n * batch):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        Rs.append(q * np.sign(np.linalg.det(q)))
    R = np.array(Rs).transpose(0, 2, 1).reshape(n * batch, 9).T
    p = rng.normal(scale=0.3, size=(3, n * batch))
    others = [rng.normal(size=(3, n * batch)) for _ in range(4)]
    return [R, p] + others


def _time(fun, args, repeat):
    fun(*args)  # warm-up
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fun(*args)
        best = min(best, (time.perf_counter() - t0) / repeat)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--divl", type=int, default=10)
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--jit", action="store_true", help="also time a JIT-compiled copy")
    args = ap.parse_args(argv)
    body = load_body()
    n = len(body.segments)
    t0 = time.perf_counter()
    f = body_wrench_function(body, FluidCoefficients(), divl=args.divl)
    t_build = time.perf_counter() - t0
    ins = [f.sx_in(i) for i in range(f.n_in())]
    outs = f(*ins)
    allin = ca.vertcat(*[ca.vec(x) for x in ins])
    allout = ca.vertcat(*[ca.vec(x) for x in outs])
    jac = ca.Function("swum_body_jac", ins, [allout, ca.jacobian(allout, allin)])
    t_jac_build = time.perf_counter() - t0 - t_build
    rng = np.random.default_rng(0)
    x1 = _random_inputs(rng, n)
    xb = _random_inputs(rng, n, args.batch)
    rows = []
    variants = [("SX VM", f, jac)]
    if args.jit:
        opts = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"]}}
        fj = ca.Function("swum_body_jit", ins, list(outs), opts)
        jj = ca.Function("swum_body_jac_jit", ins, [allout, ca.jacobian(allout, allin)], opts)
        variants.append(("JIT -O2", fj, jj))
    for label, fun, jfun in variants:
        for what, g, target in (("forces", fun, TARGET_F_US),
                                ("forces + Jacobian", jfun, TARGET_J_US)):
            call = _time(g, x1, 200) * 1e6
            gm = g.map(args.batch)
            batched = _time(gm, xb, 5) / args.batch * 1e6
            rows.append((label, what, call, batched, target))
    print(f"swum_body: {n} segments x {args.divl} slices, smooth mode; "
          f"{f.n_instructions()} SX instructions (forces), "
          f"{jac.n_instructions()} (forces + Jacobian, nnz {jac.sparsity_out(1).nnz()}); "
          f"build {t_build:.2f} s + Jacobian {t_jac_build:.2f} s")
    print(f"{'variant':8s} {'case':18s} {'call (us)':>10s} {'batched (us)':>13s} "
          f"{'target (us)':>12s} {'batched/target':>15s}")
    for label, what, call, batched, target in rows:
        print(f"{label:8s} {what:18s} {call:10.1f} {batched:13.1f} {target:12.0f} "
              f"{batched / target:15.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
