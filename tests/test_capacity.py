"""Muscle capacity, the reserve check and the moment decomposition (swimopt.optim.capacity):
the closed form against an LP solver and OpenSim 4.6, identities on SO results, the
default kick's hip-rotation reserves flagged, bad --max-reserve-ratio input."""
import json
import math
import re

import numpy as np
import pytest
from scipy.optimize import linprog

from swimopt.optim import capacity as cp
from swimopt.optim import static as st
from swimopt.cli.main import main
from swimopt.core.errors import ConfigError
from swimopt.optim.recruitment import parse_criterion

PIPE = "opensim-models/Pipelines/Gait2392_Simbody"


@pytest.fixture(scope="module")
def gait(shared):
    from swimopt.io.loads import read_external_loads
    from swimopt.model.load import load_model
    from swimopt.io.storage import read_storage

    d = shared / "data" / PIPE
    model = load_model(d / "OutputReference" / "subject01_simbody.osim")
    model.load_force_set(d / "gait2392_SO_weak_Residual_Actuators.xml")
    table = read_storage(d / "subject01_walk1_ik.mot")
    kin, Q, U, A, _ = st.kinematics_from_table(model, table, t0=0.9, t1=1.1)
    L = st.external_body_loads(model, read_external_loads(d / "subject01_walk1_grf.xml"),
                               kin.time, Q)
    # physiological mode (passive fibre forces on: some frames need the reserves)
    sf = st.build_recruitment_frames(model, kin.time, Q, U, A, L, reserves=1.0)
    return dict(dir=d, model=model, Q=Q, U=U, A=A, L=L, sf=sf, time=kin.time)


# -- the closed form ----------------------------------------------------------------
def test_closed_form_is_the_lp_optimum(gait):
    """Per coordinate and frame, max / min of the muscles' generalized force over the
    activation box solved by HiGHS (scipy.optimize.linprog) equals the closed form;
    tolerance 1e-6 relative: HiGHS' default feasibility/optimality tolerances."""
    sf = gait["sf"]
    cap = cp.capacity_from_frames(sf)
    fr = sf.frames
    m = fr.n_muscles
    assert "knee_angle_r" in cap.coordinates and "pelvis_tx" not in cap.coordinates
    bounds = list(zip(np.broadcast_to(fr.lb, (len(fr.time), fr.lb.shape[-1]))[0, :m],
                      np.broadcast_to(fr.ub, (len(fr.time), fr.ub.shape[-1]))[0, :m]))
    for t in (0, 6, 12):
        for name in ("hip_flexion_r", "knee_angle_r", "ankle_angle_l", "hip_rotation_l"):
            j = fr.coordinates.index(name)
            c = fr.A[t, j, :m]
            # the passive fibre forces' moment, from the muscles' passive forces directly
            r = c / np.where(sf.force_per_control[t, :m] != 0, sf.force_per_control[t, :m],
                             np.inf)
            pas = float(r @ sf.passive[t, :m])
            hi = -linprog(-c, bounds=bounds, method="highs").fun + pas
            lo = linprog(c, bounds=bounds, method="highs").fun + pas
            k = cap.coordinates.index(name)
            scale = max(1.0, abs(hi), abs(lo))
            assert cap.max_positive[t, k] == pytest.approx(hi, abs=1e-6 * scale)
            assert cap.max_negative[t, k] == pytest.approx(lo, abs=1e-6 * scale)
    np.testing.assert_array_equal(cap.required, sf.tau[:, list(cap.columns)])


def test_muscle_capacity_of_postures_equals_the_frames(gait):
    """static.muscle_capacity(model, Q, U) is the envelope of the frames (it does not
    depend on accelerations or loads)."""
    cap = st.muscle_capacity(gait["model"], gait["Q"][:3], gait["U"][:3])
    ref = cp.capacity_from_frames(gait["sf"])
    assert cap.coordinates == ref.coordinates
    np.testing.assert_allclose(cap.max_positive, ref.max_positive[:3], rtol=1e-12)
    np.testing.assert_allclose(cap.max_negative, ref.max_negative[:3], rtol=1e-12)


@pytest.mark.opensim
def test_max_isometric_moments_match_opensim(gait, opensim, tmp_path):
    """Maximum isometric knee-extension / hip-flexion moments (and their opposites) of
    the DGF rigid-tendon subject01 at three postures: swimopt's closed form in the
    OpenSim-compatible mode vs the sum of calcInextensibleTendonActiveFiberForce(s, 1) x
    computeMomentArm in OpenSim 4.6. The acceptance asks for 1 %; measured agreement is
    ~1e-14 relative (same DGF curves, same moment arms), so 1e-6 is asserted, which
    leaves room for platform rounding but not for a wrong curve or sign."""
    from swimopt.model.load import load_model

    names = ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"]
    postures = np.radians([[0.0, 0.0, 0.0], [30.0, -45.0, 10.0], [60.0, -90.0, -15.0]])
    out = opensim("capacity_reference.py", model=str(
        gait["dir"] / "OutputReference" / "subject01_simbody.osim"),
        workdir=str(tmp_path / "osim"), coordinates=names,
        moment_coordinates=["knee_angle_r", "hip_flexion_r"], postures=postures)
    model = load_model(out["model_dgf"])
    coords = list(model.coordinates)
    dep = set(coords) - set(model.independent_coordinates)
    Q = np.tile([c.default_value for c in model.skeleton.coordinates], (3, 1))
    for i, c in enumerate(names):
        Q[:, coords.index(c)] = postures[:, i]
    for c in dep:
        Q[:, coords.index(c)] = np.nan
    (Q, _, _), _ = model.complete(Q)
    cap = st.muscle_capacity(model, Q, np.zeros_like(Q), opensim_compatible=True)
    for k, c in enumerate(["knee_angle_r", "hip_flexion_r"]):
        j = cap.coordinates.index(c)
        # knee extension and hip flexion are the positive directions in Gait2392
        assert np.all(out["max_positive"][:, k] > 10.0)
        assert np.all(out["max_negative"][:, k] < -10.0)
        np.testing.assert_allclose(cap.max_positive[:, j], out["max_positive"][:, k],
                                   rtol=1e-6)
        np.testing.assert_allclose(cap.max_negative[:, j], out["max_negative"][:, k],
                                   rtol=1e-6)


# -- reserves ---------------------------------------------------------------------------
def test_reserve_ratios_formula():
    res = np.array([[1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])
    net = np.array([[10.0, 0.0], [10.0, 0.0], [-10.0, 0.0]])
    ratio, rmax, rall = cp.reserve_ratios(res, net, ("a", "b"))
    assert ratio["a"] == pytest.approx(0.1) and math.isnan(ratio["b"])
    assert rmax == pytest.approx(0.1) and rall == pytest.approx(0.1)


def _identities(cap: cp.Capacity, chk: cp.ReserveCheck, tol: float = 1e-6):
    """The identities linking the envelope, the reserves and the flags (N m):

    - the muscles' part of the moment (required minus reserve) lies in the envelope;
    - so wherever the required moment is outside the envelope the reserve carries at
      least the excess;
    - and at the frames not flagged the required moment lies in the envelope widened
      by the flag threshold, 5 % of max(|net|, RMS net): outside it, a frame is flagged.
    """
    assert cap.coordinates == chk.coordinates
    mus = cap.required - chk.reserve
    assert np.all(mus <= cap.max_positive + tol) and np.all(mus >= cap.max_negative - tol)
    excess = np.maximum(cap.required - cap.max_positive, cap.max_negative - cap.required)
    out = excess > tol
    assert np.all(np.abs(chk.reserve[out]) >= excess[out] - tol)
    margin = chk.threshold * np.maximum(np.abs(chk.net), np.sqrt(np.mean(chk.net ** 2, 0)))
    assert not np.any(cap.outside(margin + tol) & ~chk.excess)


def test_capacity_identities_on_an_so_result(gait):
    sf = gait["sf"]
    sol = st.solve_frames(sf.frames, parse_criterion("squared"))
    cap, chk = cp.capacity_from_frames(sf), cp.reserve_check(sf, sol.x)
    _identities(cap, chk)
    # subject01 with passive fibre forces and rigid tendons at 0.9-1.1 s: the left
    # knee needs its reserve (tests/test_so_cli.py: "too weak" frames)
    flagged = {f["coordinate"] for f in chk.flagged()}
    assert "knee_angle_l" in flagged and "knee_angle_r" not in flagged
    msg = cp.too_weak_message(chk, 0.05)
    assert "knee_angle_l" in msg and "t = " in msg
    # the warning appears exactly when a joint's ratio exceeds the limit
    for limit in (0.05, 1.0, chk.ratio_max, 0.999 * chk.ratio_max):
        assert (cp.too_weak_message(chk, limit) is None) == (chk.ratio_max <= limit), limit


def test_so_json_and_result_carry_reserves(gait, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SWIMOPT_JIT", "0")
    d = gait["dir"]
    out = tmp_path / "so"
    code = main(["so", str(d / "OutputReference" / "subject01_simbody.osim"),
                 str(d / "subject01_walk1_ik.mot"), "--external-loads",
                 str(d / "subject01_walk1_grf.xml"), "--actuators",
                 str(d / "gait2392_SO_weak_Residual_Actuators.xml"), "--reserves", "1",
                 "--t0", "0.9", "--t1", "1.1", "--max-reserve-ratio", "0.05",
                 "--out", str(out), "--json"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    summary = json.loads(cap.out)
    from swimopt.results.result import Result

    res = Result.load(out / "solution.h5")
    for key in ("capacity/max_positive", "capacity/max_negative", "capacity/required",
                "reserve_moments", "reserve_excess"):
        assert key in res.series, key
    assert summary["reserve_ratio_max"] == res.scalars["reserve_ratio_max"][0]
    worst = summary["reserves"]["worst_coordinate"]
    assert summary["reserves"]["reserve_ratio"][worst] == summary["reserve_ratio_max"]
    flagged = {f["coordinate"]: f for f in summary["reserves"]["flagged"]}
    ex = res.series["reserve_excess"]
    for j, c in enumerate(ex.labels):
        rows = np.flatnonzero(ex.values[:, j])
        assert (c in flagged) == bool(rows.size)
        if rows.size:
            np.testing.assert_allclose(flagged[c]["times"], res.time[rows])
    assert summary["warnings"] and "knee_angle_l" in summary["warnings"][0]
    assert any("too weak" in ln and "knee_angle_l" in ln for ln in cap.err.splitlines())
    # each flag's kind, in the JSON as in the stored series
    beyond = _joint_envelope_consistent(res, keys=[""])
    hard = res.series["reserve_beyond_capacity"]
    assert hard.labels == ex.labels
    for j, c in enumerate(ex.labels):
        if c not in flagged:
            continue
        f = flagged[c]
        rows = np.flatnonzero(hard.values[:, j])
        np.testing.assert_allclose(f["beyond_capacity"]["times"], res.time[rows])
        assert f["beyond_capacity"]["n_frames"] + f["criterion_choice"]["n_frames"] == \
            f["n_frames"]
        assert f["kind"] == {(True, False): "beyond capacity", (True, True): "both",
                             (False, True): "criterion's choice"}[
            (bool(f["beyond_capacity"]["n_frames"]), bool(f["criterion_choice"]["n_frames"]))]
    # the left knee needs its reserve whatever the criterion (passive fibre forces)
    assert flagged["knee_angle_l"]["beyond_capacity"]["n_frames"] > 0
    assert "beyond the muscles' capacity" in summary["warnings"][0]
    assert summary["reserves"]["n_beyond_capacity_frames"] == \
        res.scalars["n_beyond_capacity_frames"][0] == \
        (ex.values.astype(bool) & beyond).any(axis=1).sum() > 0


@pytest.mark.parametrize("value", ["0", "-0.1", "1.5", "nan", "abc"])
def test_bad_max_reserve_ratio_is_one_line(gait, tmp_path, capsys, value):
    d = gait["dir"]
    code = main(["so", str(d / "OutputReference" / "subject01_simbody.osim"),
                 str(d / "subject01_walk1_ik.mot"), "--out", str(tmp_path / "o"),
                 f"--max-reserve-ratio={value}"])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swimopt: error: --max-reserve-ratio")
    assert "(0, 1]" in lines[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("value", [0, 1.5, -1.0, True])
def test_bad_max_reserve_ratio_in_toml(tmp_path, value):
    from swimopt.problems.registry import load_problem

    p = tmp_path / "p.toml"
    p.write_text('[problem]\nname = "k"\nkind = "breaststroke_kick"\n'
                 f'[breaststroke_kick]\nmax_reserve_ratio = {str(value).lower()}\n')
    with pytest.raises(ConfigError, match="max_reserve_ratio"):
        load_problem(p)


# -- the moment decomposition --------------------------------------------------------
def test_decomposition_sums_to_the_net_moment():
    """A short forward-simulated kick: inertia + gravity + the four SWUM terms sum to
    the inverse-dynamics moment with all fluid loads to 1e-8 N m at every frame, and so
    do the per-segment fluid moments (inverse dynamics is affine in the loads)."""
    from swimopt.swimming import breaststroke as bs

    sim = bs.simulate_kick(1.2, 2, 20, 0.8)
    t, q, qd, qdd = bs.last_cycle(sim)
    model = sim.model
    loads = bs.fluid_loads(sim, q, qd, qdd)[0]
    net = np.atleast_2d(model.inverse_dynamics(q, qd, qdd, loads, reduced=True))
    by_term, by_segment = bs.fluid_load_groups(model, q, qd, qdd, sim.mbs)
    assert tuple(by_term) == bs.FLUID_TERMS
    for groups in (by_term, by_segment):
        dec = cp.moment_decomposition(model, q, qd, qdd, groups)
        assert {"inertia", "gravity"} <= set(dec)
        np.testing.assert_allclose(sum(dec.values()), net, rtol=0, atol=1e-8)
    # the fluid terms matter at the hip (not a decomposition into zeros)
    j = list(model.independent_coordinates).index("hip_adduction_r")
    assert np.abs(dec["right_foot"][:, j]).max() > 1.0


# -- the former default kick, 100 m pace (one solve shared by the tests below) --------------------------
@pytest.fixture(scope="module")
def kick(tmp_path_factory):
    """``problems/breaststroke_kick.toml`` with the former default kick (the key points at
    the 100 m pace, cycle_time = 1.2 s; ~2.5 min) and max_reserve_ratio = 0.05."""
    from pathlib import Path

    from swimopt.problems.registry import load_problem, run_problem

    text = (Path(__file__).parents[1] / "problems" / "breaststroke_kick.toml").read_text()
    text, n = re.subn(r"(?m)^cycle_time = .*$", "cycle_time = 1.2", text)
    assert n == 1
    if "max_reserve_ratio" not in text:
        text = text.replace("[breaststroke_kick]\n",
                            "[breaststroke_kick]\nmax_reserve_ratio = 0.05\n")
    path = tmp_path_factory.mktemp("kick") / "breaststroke_kick.toml"
    path.write_text(text)
    return run_problem(load_problem(path), progress=lambda *a: None)


@pytest.mark.slow
def test_100m_pace_kick_flags_its_hip_rotation_frames(kick):
    r = kick
    for crit in ("squared", "minmax", "power_3"):
        rep = r.solver[f"{crit}/reserves"]
        flagged = {f["coordinate"]: f for f in rep["flagged"]}
        for side in "rl":
            f = flagged[f"hip_rotation_{side}"]
            # the push phase, 37-47 % of the 1.2 s cycle
            assert f["n_frames"] >= 3
            assert all(0.40 <= t <= 0.60 for t in f["times"])
        assert r.scalars[f"{crit}/reserve_ratio_max"][0] > 0.05
        assert any(w.startswith(f"{crit}:") and "hip_rotation_r" in w and "t = " in w
                   for w in r.solver["warnings"])
        # the push's hip rotation is beyond the muscles' capacity (the joint LP needs
        # the reserve too), named with its times in the flags and the warning
        for side in "rl":
            hard = flagged[f"hip_rotation_{side}"]["beyond_capacity"]
            assert hard["n_frames"] >= 3 and hard["needed"] > 0
            assert all(0.40 <= t <= 0.60 for t in hard["times"])
        assert any(w.startswith(f"{crit}:") and "too weak" in w and
                   "hip_rotation_r (" in w and "beyond the muscles' capacity at t = " in w
                   for w in r.solver["warnings"])
        assert r.scalars[f"{crit}/n_beyond_capacity_frames"][0] >= 3
        chk_cols = r.series[f"{crit}/reserve_excess"].labels
        assert chk_cols == r.series["capacity/max_positive"].labels
    # the criteria compared on the frames none of them needed reserves for
    ok = ~np.any([r.series[f"{c}/reserve_excess"].values.astype(bool).any(axis=1)
                  for c in ("squared", "minmax", "power_3")], axis=0)
    assert r.scalars["n_muscle_feasible_all"][0] == ok.sum() and 0 < ok.sum() < 60
    sq = r.series["squared/activations"].values[ok]
    mm = r.series["minmax/activations"].values[ok]
    assert r.scalars["minmax/feasible/mean_abs_difference"][0] == pytest.approx(
        np.abs(mm - sq).mean())
    assert r.scalars["minmax/feasible/peak_activation"][0] <= r.scalars[
        "squared/feasible/peak_activation"][0] + 1e-6


@pytest.mark.slow
def test_100m_pace_kick_capacity_identities_and_decomposition(kick):
    r = kick
    cap = cp.Capacity(r.time, r.series["capacity/max_positive"].labels, (),
                      r.series["capacity/max_positive"].values,
                      r.series["capacity/max_negative"].values,
                      r.series["capacity/required"].values)
    for crit in ("squared", "minmax", "power_3"):
        res = r.series[f"{crit}/reserve_moments"].values
        ratio, rmax, rall = cp.reserve_ratios(res, cap.required, cap.coordinates)
        excess = r.series[f"{crit}/reserve_excess"].values.astype(bool)
        chk = cp.ReserveCheck(r.time, cap.coordinates, res, cap.required, ratio, rmax,
                              rall, excess)
        _identities(cap, chk)
        assert rmax == pytest.approx(r.scalars[f"{crit}/reserve_ratio_max"][0])
    # the hip rotation moment leaves the envelope in the push phase
    j = cap.coordinates.index("hip_rotation_r")
    assert cap.outside()[:, j].any()
    # the joint envelope: required outside it (beyond the 5 % threshold) exactly at the
    # beyond-capacity flags, which include the push's hip rotation
    beyond = _joint_envelope_consistent(r)
    assert beyond[:, j].sum() >= 3
    assert r.solver["capacity"]["n_beyond_capacity_frames"] == beyond.any(axis=1).sum()
    gf = r.series["generalized_forces"]
    keys = [k for k in r.series if k.startswith("moments/")]
    assert {k.split("/")[1] for k in keys} == {"inertia", "gravity", "added_mass",
                                               "normal_drag", "tangential_drag",
                                               "buoyancy"}
    total = sum(r.series[k].values for k in keys)
    np.testing.assert_allclose(total, gf.values, rtol=0, atol=1e-8)
    assert r.solver["moment_sources"]["hip_rotation_r"][0]["segment"] == "right_foot"


def test_dynamic_kinds_capacity_from_the_muscle_moments():
    """The collocation dynamics' capacity (rigid tendons): the Jacobian columns equal
    the muscle moments at a = e_i minus those at a = 0 (the moments are affine in a),
    summed in closed form; the reserve flags follow the reserves given."""
    from swimopt.swimming import dynamic as D
    from swimopt.model.load import load_model

    model = load_model("swimmer")
    d = D.swimmer_dynamics(model)
    ref = D.kick_reference_trajectory(model)
    q, u = ref.q[::20][:3], ref.qd[::20][:3]
    k, m = q.shape[0], len(d.muscles)
    tau = np.asarray(d.inverse_dynamics.map(k)(q.T, u.T, np.zeros_like(q).T)[0]).T
    a = np.full((k, m), 0.05)
    r = np.zeros((k, len(d.reserves)))
    j = d.reserves.index("hip_rotation_r")
    r[1, j] = 0.5 * abs(tau[1, d.coordinates.index("hip_rotation_r")]) + 1.0
    out = D._capacity_series(d, np.arange(k, dtype=float), q, u, tau, a, r)
    hi = out["capacity/max_positive"]
    c = hi.labels.index("hip_rotation_r")
    i_c = d.coordinates.index("hip_rotation_r")
    amin = np.array([p.min_control for p in d.muscle_parameters])
    for t in range(k):
        t0 = np.asarray(d.muscle_forces(q[t], u[t], np.zeros(m))[1]).ravel()
        cols = np.array([np.asarray(d.muscle_forces(q[t], u[t], np.eye(m)[i])[1]).ravel()
                         - t0 for i in range(m)])[:, i_c]
        expect = t0[i_c] + np.maximum(cols * amin, cols).sum()
        assert hi.values[t, c] == pytest.approx(expect, rel=1e-9, abs=1e-9)
    ex = out["reserve_excess"]
    assert ex.values[1, ex.labels.index("hip_rotation_r")] == 1.0
    assert ex.values[[0, 2], ex.labels.index("hip_rotation_r")].sum() == 0.0


# -- the default kick (200 m pace): its push inside the muscles' envelope ---------------
@pytest.fixture(scope="module")
def push_200m():
    """One forward simulation of the default kick (swimopt.swimming.kick.DEFAULT_CYCLE_TIME, 4
    cycles: the cycle speed, 0.310 m/s, is within 4 % of the 8-cycle 0.300 by then) and
    the muscle capacity at the push frames of its last cycle (32-59 % of the cycle),
    rigid tendons and passive fibre forces off as in problems/breaststroke_kick.toml."""
    from swimopt.swimming import breaststroke as bs
    from swimopt.swimming.kick import DEFAULT_CYCLE_TIME

    sim = bs.simulate_kick(cycles=4)
    assert sim.cycle_time == DEFAULT_CYCLE_TIME
    t, q, qd, qdd = bs.last_cycle(sim)
    push = np.flatnonzero((t / sim.cycle_time >= 0.32) & (t / sim.cycle_time < 0.59))
    loads = bs.fluid_loads(sim, q, qd, qdd)[0]
    sf = st.build_recruitment_frames(sim.model, t[push], q[push], qd[push], qdd[push],
                                     [loads[i] for i in push], reserves=1.0,
                                     ignore_passive_fiber_force=True)
    return cp.capacity_from_frames(sf)


@pytest.mark.slow
def test_default_kick_push_is_inside_the_capacity_envelope(push_200m):
    """At the 200 m pace every actuated coordinate's required moment lies inside
    [max_negative, max_positive] at every push frame (at the 100 m pace the hip
    rotation leaves it: test_100m_pace_kick_capacity_identities_and_decomposition), and
    the push still loads the hip rotators: the question is not made trivial. Bounds
    measured: the hip rotation demand reaches 0.74 of the external-rotation capacity
    (-55 of -74 N m); 0.5 is asserted."""
    cap = push_200m
    assert cap.required.shape[0] >= 15          # the 27 % push of 60 frames per cycle
    assert not cap.outside().any(), [c for c, o in zip(cap.coordinates,
                                                       cap.outside().any(axis=0)) if o]
    j = cap.coordinates.index("hip_rotation_r")
    use = np.where(cap.required[:, j] < 0, cap.required[:, j] / cap.max_negative[:, j],
                   cap.required[:, j] / cap.max_positive[:, j])
    assert 0.5 <= use.max() < 1.0


# -- the joint feasibility LP and the conditional envelope ----------------------------------
def _scale(net):
    """The flags' measure, max(|net|, RMS over the frames), written out independently."""
    return np.maximum(np.abs(net), np.sqrt(np.mean(np.asarray(net) ** 2, axis=0)))


def test_joint_lp_one_coordinate_is_the_interval_distance():
    """One coordinate, two antagonists (+5 and -3 N m per unit activation, a_min 0.1 and
    0, passive +1 N m): the muscles produce exactly [1 + 0.5 - 3, 1 + 5] = [-1.5, 6]; the
    least reserve is the required moment's distance from that interval, the
    conditional envelope (no other coordinate) is the interval, and a frame is beyond
    capacity iff that distance exceeds 5 % of max(|tau|, RMS tau). Tolerance 1e-7 N m:
    HiGHS' default feasibility tolerance on rows of order 1."""
    tau = np.array([-4.0, -1.5, 0.0, 2.0, 6.0, 6.2, 9.0])
    N = tau.size
    A = np.tile([[[5.0, -3.0, 1.0]]], (N, 1, 1))       # two muscles, one reserve
    lb, ub = np.array([0.1, 0.0, -np.inf]), np.array([1.0, 1.0, np.inf])
    T, b = tau[:, None], tau[:, None] - 1.0
    jc = cp.joint_capacity_of(np.arange(N) * 0.1, ["q"], A, 2, lb, ub, T, b)
    lo, hi = -1.5, 6.0
    need = np.where(tau > hi, tau - hi, np.where(tau < lo, tau - lo, 0.0))
    np.testing.assert_allclose(jc.reserve[:, 0], need, rtol=0, atol=1e-7)
    np.testing.assert_allclose(jc.max_positive[:, 0], hi, rtol=0, atol=1e-7)
    np.testing.assert_allclose(jc.max_negative[:, 0], lo, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(jc.feasible, (tau >= lo) & (tau <= hi))
    s = _scale(tau)
    np.testing.assert_array_equal(jc.beyond()[:, 0], np.abs(need) > 0.05 * s)
    # one coordinate: the conditional envelope is the isolated one
    cap = cp.capacity_of(jc.time, ["q"], A, 2, lb, ub, T, b)
    np.testing.assert_allclose(cap.max_positive, jc.max_positive, atol=1e-7)
    np.testing.assert_allclose(cap.max_negative, jc.max_negative, atol=1e-7)


# two coordinates (hip, knee), three muscles (N m per unit activation, a in [0, 1]):
# a hip flexor (+10 hip), a biarticular one (+10 hip, +10 knee) and a knee flexor
# (-10 knee); one reserve per coordinate
_BI = np.array([[10.0, 10.0, 0.0, 1.0, 0.0],
                [0.0, 10.0, -10.0, 0.0, 1.0]])


def _biarticular(tau):
    tau = np.atleast_2d(np.asarray(tau, float))
    N = tau.shape[0]
    A = np.tile(_BI, (N, 1, 1))
    lb = np.array([0, 0, 0, -np.inf, -np.inf], float)
    ub = np.array([1, 1, 1, np.inf, np.inf], float)
    return A, lb, ub, tau


def test_joint_lp_biarticular_conflict_closed_form():
    """Required (hip, knee) = (18, -8) N m lies inside each coordinate's isolated
    envelope (hip [0, 20], knee [-10, 10]) but not jointly: the hip needs the
    biarticular muscle at a2 >= 0.8, the knee needs a3 = a2 + 0.8 <= 1. With a1 = a3 = 1
    the reserves are r_hip = 8 - 10 a2 and r_knee = 2 - 10 a2 (scales 18 and 8 N m: the
    frame's |tau|, above the RMS over the two frames). The least reserve beyond 5 %,
    max(0, |r_hip|/18 - 0.05) + max(0, |r_knee|/8 - 0.05), falls with a2 while
    |r_knee| <= 0.4 and rises after (slope 10/8 - 10/18 > 0): a2 = 0.24, r = (5.6, -0.4):
    the hip is beyond capacity (31 %), the knee at exactly 5 % is not. The conditional
    envelopes: hip with the knee's muscles at 2.4 - 10 = -7.6 gives a2 = a3 - 0.76 in
    [0, 0.24], so [0, 12.4] (18 is 5.6 outside); knee with the hip at 12.4 gives a2 in
    [0.24, 1], so [-7.6, 10] (-8 is 0.4 outside). Frame 2, (15, 5), is feasible
    (a = 1, 0.5, 0): no reserve, required inside both envelopes (hip with the knee at
    5: a2 = a3 + 0.5, so [5, 20]; knee with the hip at 15: a2 in [0.5, 1], so [-5, 10]).
    Tolerance 1e-6 N m (HiGHS' 1e-7 on rows scaled by 8-18 N m; measured 2e-8)."""
    A, lb, ub, tau = _biarticular([[18.0, -8.0], [15.0, 5.0]])
    cap = cp.capacity_of([0.0, 0.1], ["hip", "knee"], A, 3, lb, ub, tau, tau)
    assert not cap.outside().any()                    # the isolated envelopes miss it
    jc = cp.joint_capacity_of([0.0, 0.1], ["hip", "knee"], A, 3, lb, ub, tau, tau)
    np.testing.assert_allclose(jc.reserve, [[5.6, -0.4], [0.0, 0.0]], atol=1e-6)
    np.testing.assert_allclose(jc.max_positive, [[12.4, 10.0], [20.0, 10.0]], atol=1e-6)
    np.testing.assert_allclose(jc.max_negative, [[0.0, -7.6], [5.0, -5.0]], atol=1e-6)
    np.testing.assert_array_equal(jc.beyond(), [[True, False], [False, False]])
    np.testing.assert_array_equal(jc.feasible, [False, True])
    np.testing.assert_allclose(jc.distance(), np.abs(jc.reserve), atol=1e-6)
    # the LP bounds every other solution: none keeps the hip within 5 % (a grid over
    # the box, reserves from the equilibrium)
    g = np.linspace(0, 1, 21)
    a = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    r = tau[0] - a @ _BI[:, :3].T
    excess = np.maximum(np.abs(r) / [18.0, 8.0] - 0.05, 0).sum(axis=1)
    assert excess.min() >= (5.6 / 18 - 0.05) - 1e-9


def test_flags_are_classified_beyond_capacity_or_criterion_choice():
    """The biarticular case solved by a 'criterion' that keeps reserves where the
    muscles could do without: frame 1 at the LP's optimum (hip beyond capacity), frame
    2 with a2 = 0.3 (reserves 2 N m at the hip and the knee, the criterion's choice).
    The stored flags, the summary and the too-weak warning say which kind each is."""
    A, lb, ub, tau = _biarticular([[18.0, -8.0], [15.0, 5.0]])
    t = np.array([0.0, 0.1])
    jc = cp.joint_capacity_of(t, ["hip", "knee"], A, 3, lb, ub, tau, tau)
    x = np.array([[1.0, 0.24, 1.0, 5.6, -0.4], [1.0, 0.3, 0.0, 2.0, 2.0]])
    np.testing.assert_allclose(np.einsum("nka,na->nk", A, x), tau, atol=1e-12)
    chk = cp.check_of(t, ["hip", "knee"], A, 3, tau, x, joint=jc)
    np.testing.assert_array_equal(chk.excess, [[True, False], [True, True]])
    np.testing.assert_array_equal(chk.beyond_capacity, [[True, False], [False, False]])
    np.testing.assert_array_equal(chk.criterion_choice, [[False, False], [True, True]])
    fl = {f["coordinate"]: f for f in chk.flagged()}
    assert fl["hip"]["kind"] == "both" and fl["knee"]["kind"] == "criterion's choice"
    assert fl["hip"]["beyond_capacity"]["times"] == [0.0]
    assert fl["hip"]["beyond_capacity"]["needed"] == pytest.approx(5.6, abs=1e-6)
    assert fl["hip"]["criterion_choice"]["times"] == [0.1]
    assert fl["hip"]["criterion_choice"]["peak_reserve"] == pytest.approx(2.0)
    summ = chk.summary()
    assert summ["n_beyond_capacity_frames"] == 1 and summ["n_criterion_choice_frames"] == 1
    msg = cp.too_weak_message(chk, 0.05)
    assert msg.startswith("the muscles are too weak")
    assert "beyond the muscles' capacity at t = 0.000 s" in msg
    assert "the criterion's choice at t = 0.100 s" in msg
    series, scalars, _, _ = cp.reserve_entries(chk, "c/", 0.05)
    np.testing.assert_array_equal(series["c/reserve_beyond_capacity"].values,
                                  [[1.0, 0.0], [0.0, 0.0]])
    assert scalars["c/n_beyond_capacity_frames"][0] == 1.0
    # only the criterion's choice: the warning does not call the model too weak
    chk2 = cp.check_of(t[1:], ["hip", "knee"], A[1:], 3, tau[1:], x[1:],
                       joint=cp.joint_capacity_of(t[1:], ["hip", "knee"], A[1:], 3, lb,
                                                  ub, tau[1:], tau[1:]))
    msg2 = cp.too_weak_message(chk2, 0.05)
    assert "too weak" not in msg2 and "the criterion's choice at t = 0.100 s" in msg2
    assert "reserves up to 2" in msg2


def _joint_envelope_consistent(r, prefix="", keys=None):
    """A result's joint capacity against its own series (``keys``: the criteria's series
    prefixes, default every criterion of a kick result; ``[""]`` for an SO result): the
    required moment lies in the conditional envelope widened by 5 % of max(|tau|, RMS)
    exactly where the unavoidable reserve is within that (not beyond capacity), its
    distance from the envelope is that reserve, inside the envelope itself at the frames
    the muscles do alone, the envelope within the isolated one, no criterion's solution
    with less reserve beyond 5 % than the LP (the criteria's solvers are independent of
    HiGHS), and the stored beyond-capacity flags = the criterion's flags where the LP is
    beyond. Tolerance 1e-6 of the moment scale: HiGHS' 1e-7 feasibility tolerance on rows
    scaled to it. Returns the beyond mask."""
    def g(k):
        return r.series[f"{prefix}{k}"].values

    req, hi, lo, need = (g(f"capacity/{k}") for k in ("required", "joint_max_positive",
                                                       "joint_max_negative",
                                                       "joint_reserve"))
    s = _scale(req)
    tol = 1e-6 * s
    dist = np.maximum(np.maximum(req - hi, lo - req), 0)
    assert np.all(np.abs(dist - np.abs(need)) <= tol)
    beyond = np.abs(need) > (0.05 + 1e-6) * s
    assert np.all(dist[beyond] > 0.05 * s[beyond])
    assert np.all(dist[~beyond] <= 0.05 * s[~beyond] + tol[~beyond])
    ok = ~(np.abs(need) > 1e-6 * s).any(axis=1)
    assert np.all(dist[ok] <= tol[ok])
    assert np.all(hi <= g("capacity/max_positive") + tol)
    assert np.all(lo >= g("capacity/max_negative") - tol)
    lp_excess = np.maximum(np.abs(need) / s - 0.05, 0).sum(axis=1)
    if keys is None:
        keys = [c.replace(":", "_") + "/" for c in r.solver["criteria"]]
    for key in keys:
        res = g(f"{key}reserve_moments")
        assert np.all(np.maximum(np.abs(res) / s - 0.05, 0).sum(axis=1)
                      >= lp_excess - 1e-6), key
        ex = g(f"{key}reserve_excess").astype(bool)
        np.testing.assert_array_equal(g(f"{key}reserve_beyond_capacity").astype(bool),
                                      ex & beyond)
        assert r.scalars[f"{prefix}{key}n_beyond_capacity_frames"][0] == \
            (ex & beyond).any(1).sum()
        assert r.scalars[f"{prefix}{key}n_criterion_choice_frames"][0] == \
            (ex & ~beyond).any(1).sum()
    return beyond


def test_committed_main_job_flags_are_the_criterion_choice():
    """results/breaststroke_kick (no re-solve): for every criterion the required moment
    lies within the joint envelope (widened by the 5 % flag threshold) wherever not
    flagged beyond capacity, and outside at the beyond-capacity flags; the main job has
    none. Its only flags, power:3 at t = 0.693 s on knee rotation and ankle (reserves
    0.31 and 0.10 N m), are the criterion's choice: the joint LP needs 1.4 N m (2.5 %)
    of hip rotation there and nothing above 5 %."""
    from pathlib import Path

    from swimopt.results.result import Result

    r = Result.load(Path(__file__).parents[1] / "results" / "breaststroke_kick" /
                    "solution.h5")
    beyond = _joint_envelope_consistent(r)
    assert not beyond.any()
    assert r.solver["capacity"]["n_beyond_capacity_frames"] == 0
    for c in ("squared", "minmax", "power_3"):
        rep = r.solver[f"{c}/reserves"]
        assert rep["n_beyond_capacity_frames"] == 0
        assert all(f["kind"] == "criterion's choice" for f in rep["flagged"])
    flagged = {f["coordinate"]: f for f in r.solver["power_3/reserves"]["flagged"]}
    assert {"knee_rotation_r", "knee_rotation_l"} <= set(flagged)
    assert flagged["knee_rotation_r"]["criterion_choice"]["times"] == pytest.approx([0.6933],
                                                                                    abs=1e-3)


# -- the stacked (block-diagonal) LPs against one LP per solve ------------------------------
# joint_capacity_of solves the least-reserve LPs of all frames, and the envelope's 2k LPs
# of several frames, as single block-diagonal HiGHS calls restricted to each coordinate's
# component. The reference below is the implementation it replaced: one dense
# scipy.optimize.linprog call (HiGHS with its defaults, presolve included) per LP, over
# all actuated coordinates. Tolerances: HiGHS' primal and dual feasibility tolerances are
# 1e-7 on the LPs' rows, which are scaled to the flag measure s = max(|tau|, RMS tau)
# (entries of order 1); an optimum value, moved by the row violations times the LP's
# multipliers (of order 1), and scaled back to N m is therefore good to a few 1e-7 s:
# 1e-6 s is asserted. Measured: 3.4e-7 s at one random frame (HiGHS without presolve
# stops within its tolerance there, the reference with presolve exactly), otherwise
# <= 2e-13 s; 3e-12 s on the Gait2392 frames.
def _reference_lp(c, **kw):
    res = linprog(c, method="highs", **kw)
    assert res.status == 0, res.message
    return res


def _reference_joint_capacity(A, n_muscles, lb, ub, tau, b, threshold=0.05):
    """(reserve, max_positive, max_negative) (N, k), one linprog call per LP."""
    A = np.asarray(A, float)
    N, m = A.shape[0], int(n_muscles)
    cols = cp._actuated(A, m)
    k = len(cols)
    tau = np.asarray(tau, float)
    req, pas = tau[:, cols], (tau - np.asarray(b, float))[:, cols]
    s = _scale(req)
    lo_b = np.broadcast_to(np.asarray(lb, float)[..., :m], (N, m))
    hi_b = np.broadcast_to(np.asarray(ub, float)[..., :m], (N, m))
    out = np.zeros((3, N, k))
    I = np.eye(k)
    for n in range(N):
        Am = A[n][cols][:, :m]
        M, bs = Am / s[n][:, None], (req[n] - pas[n]) / s[n]
        box = list(zip(lo_b[n], hi_b[n]))
        A0 = np.hstack([M, I, -I])
        x = _reference_lp(np.r_[np.zeros(m), np.ones(2 * k)], A_eq=A0, b_eq=bs,
                          bounds=box + [(0, None)] * (2 * k)).x
        a = x[:m]
        if np.abs(x[m:m + k] - x[m + k:]).max() > threshold:
            c1 = np.r_[np.zeros(m + 2 * k), np.ones(k)]
            A1 = np.hstack([A0, np.zeros((k, k))])
            U1 = np.hstack([np.zeros((k, m)), I, I, -I])
            bnd = box + [(0, None)] * (3 * k)
            f1 = _reference_lp(c1, A_eq=A1, b_eq=bs, A_ub=U1, b_ub=np.full(k, threshold),
                               bounds=bnd).fun
            a = _reference_lp(np.r_[np.zeros(m), np.ones(2 * k), np.zeros(k)], A_eq=A1,
                              b_eq=bs, A_ub=np.vstack([U1, c1]),
                              b_ub=np.r_[np.full(k, threshold), f1 + 1e-9],
                              bounds=bnd).x[:m]
        a = np.clip(a, lo_b[n], hi_b[n])
        target = M @ a
        out[0, n] = req[n] - pas[n] - Am @ a
        for j in range(k):
            rest = np.arange(k) != j
            kw = dict(A_eq=M[rest], b_eq=target[rest]) if k > 1 else {}
            out[1, n, j] = pas[n, j] - _reference_lp(-M[j], bounds=box, **kw).fun * s[n, j]
            out[2, n, j] = pas[n, j] + _reference_lp(M[j], bounds=box, **kw).fun * s[n, j]
    return out


def _assert_matches_reference(jc, ref):
    """The joint capacity's reserve and envelope against the one-LP-per-solve values,
    to 1e-6 of the flag measure (see the section's comment)."""
    tol = 1e-6 * jc.scale
    for name, r in zip(("reserve", "max_positive", "max_negative"), ref):
        d = np.abs(getattr(jc, name) - r)
        assert np.all(d <= tol), (name, float((d / jc.scale).max()))


def _random_frames(rng, N, sizes, muscles_per_block, coupled=True, graded=True):
    """N frames of independent blocks (coordinates, muscles): random moment arms (N m per
    unit activation, +-0.5-20, each muscle on 1-3 of its block's coordinates when
    coupled, on exactly one otherwise; every coordinate actuated), a_min 0.01, one
    reserve per coordinate, required moments growing over the frames from well inside
    the muscles' reach to partly beyond it (``graded``; otherwise up to 0.8 of it on
    every coordinate, mostly beyond it jointly), a random passive moment."""
    k, m = sum(sizes), sum(muscles_per_block)
    A = np.zeros((N, k, m + k))
    r0 = c0 = 0
    for nk, nm in zip(sizes, muscles_per_block):
        for i in range(nm):
            # coordinate i % nk (each coordinate actuated), coupled: and 0-2 others
            others = rng.permutation(np.delete(np.arange(nk), i % nk))
            span = np.r_[i % nk, others[:rng.integers(0, 3) if coupled else 0]]
            arm = rng.uniform(0.5, 20.0, (N, span.size)) * rng.choice([-1, 1], span.size)
            A[:, r0 + span, c0 + i] = arm
        r0, c0 = r0 + nk, c0 + nm
    A[:, :, m:] = np.eye(k)
    lb = np.r_[np.full(m, 0.01), np.full(k, -np.inf)]
    ub = np.r_[np.ones(m), np.full(k, np.inf)]
    span = np.abs(A[:, :, :m]).sum(axis=2)
    reach = np.linspace(0.05, 0.8, N)[:, None] if graded else 0.8
    tau = rng.uniform(-1.0, 1.0, (N, k)) * span * reach
    b = tau - rng.uniform(-1.0, 1.0, (N, k))
    return np.arange(N) * 0.01, [f"q{j}" for j in range(k)], A, m, lb, ub, tau, b


def test_joint_lp_decoupled_envelope_is_the_closed_form():
    """Each muscle on one coordinate: no coordinate's moment constrains another's, so
    the conditional envelope is the isolated one, the closed form (passive moment plus
    the sum over the coordinate's muscles of max / min of r F a at the box's ends), and
    the least reserve is the required moment's distance from it. Random frames, several
    coordinates; tolerance as the section's comment."""
    rng = np.random.default_rng(15)
    t, names, A, m, lb, ub, tau, b = _random_frames(rng, 9, [3, 2, 4], [7, 5, 9],
                                                    coupled=False)
    jc = cp.joint_capacity_of(t, names, A, m, lb, ub, tau, b)
    Am = A[:, :, :m]
    hi = (tau - b) + np.maximum(Am * lb[:m], Am * ub[:m]).sum(axis=2)
    lo = (tau - b) + np.minimum(Am * lb[:m], Am * ub[:m]).sum(axis=2)
    tol = 1e-6 * jc.scale
    assert np.all(np.abs(jc.max_positive - hi) <= tol)
    assert np.all(np.abs(jc.max_negative - lo) <= tol)
    need = np.where(tau > hi, tau - hi, np.where(tau < lo, tau - lo, 0.0))
    assert np.all(np.abs(jc.reserve - need) <= tol)
    assert (need != 0).any() and (need == 0).any()        # both kinds of frame occur


@pytest.mark.parametrize("seed, graded", [(0, True), (1, True), (2, True), (0, False),
                                          (1, False)])
def test_joint_lp_stacked_equals_one_lp_per_solve_random(seed, graded):
    """Random coupled frames of three independent 'limbs' (the components the envelope
    is restricted to), some beyond the muscles (the lexicographic re-solve), more
    frames than one envelope stack: the same reserves and envelopes as one linprog call
    per LP over all coordinates, and the identities of the envelope (distance =
    reserve, inside the isolated envelope)."""
    rng = np.random.default_rng(seed)
    t, names, A, m, lb, ub, tau, b = _random_frames(rng, 11, [4, 3, 1], [9, 6, 2],
                                                    graded=graded)
    jc = cp.joint_capacity_of(t, names, A, m, lb, ub, tau, b)
    ref = _reference_joint_capacity(A, m, lb, ub, tau, b)
    assert (np.abs(ref[0]) > 0.05 * jc.scale).any()       # the re-solve is exercised
    _assert_matches_reference(jc, ref)
    np.testing.assert_allclose(jc.distance(), np.abs(jc.reserve), rtol=0,
                               atol=1e-6 * jc.scale.max())
    cap = cp.capacity_of(t, names, A, m, lb, ub, tau, b)
    assert np.all(jc.max_positive <= cap.max_positive + 1e-6 * jc.scale)
    assert np.all(jc.max_negative >= cap.max_negative - 1e-6 * jc.scale)


def test_joint_lp_stacked_equals_one_lp_per_solve_gait2392(gait):
    """Gait2392 subject01 (physiological mode, 17 actuated coordinates in three
    components: the legs and the lumbar joint): the joint capacity equals one linprog
    call per LP."""
    sf = gait["sf"]
    fr = sf.frames
    jc = cp.joint_capacity_from_frames(sf)
    ref = _reference_joint_capacity(fr.A, fr.n_muscles, fr.lb, fr.ub, sf.tau, fr.b)
    assert len(jc.coordinates) == 17
    _assert_matches_reference(jc, ref)


def test_joint_lp_failure_names_its_frame():
    """An LP HiGHS cannot solve (an unbounded activation at the third frame: its
    envelope is unbounded) is a SolveError at that frame's time, although the frames
    are solved stacked."""
    from swimopt.core.errors import SolveError

    rng = np.random.default_rng(3)
    t, names, A, m, lb, ub, tau, b = _random_frames(rng, 6, [3], [6])
    lb, ub = np.tile(lb, (6, 1)), np.tile(ub, (6, 1))
    ub[2, 0] = np.inf
    with pytest.raises(SolveError, match=r"t = 0\.02 s"):
        cp.joint_capacity_of(t, names, A, m, lb, ub, tau, b)


def test_joint_lp_stack_failing_numerically_falls_back_to_single_frames(monkeypatch):
    """A stacked LP that fails although each of its frames solves alone (numerically, e.g.
    at HiGHS's iteration limit; simulated here by failing every stack of more than one
    frame) gives the frames' own results, equal to the stacked ones."""
    from swimopt.core.errors import SolveError

    rng = np.random.default_rng(5)
    t, names, A, m, lb, ub, tau, b = _random_frames(rng, 7, [3], [6])
    want = cp.joint_capacity_of(t, names, A, m, lb, ub, tau, b)
    least, env_solve = cp._least_reserve, cp._Envelope.solve

    def only_single(fn):
        def wrapped(*args, **kw):
            M = args[1] if fn is env_solve else args[0]
            if M.shape[0] > 1:
                raise SolveError("stack failed", where="test")
            return fn(*args, **kw)
        return wrapped

    monkeypatch.setattr(cp, "_least_reserve", only_single(least))
    monkeypatch.setattr(cp._Envelope, "solve", only_single(env_solve))
    got = cp.joint_capacity_of(t, names, A, m, lb, ub, tau, b)
    # the same LPs, solved alone: HiGHS's feasibility tolerance 1e-7 on rows scaled by s
    # (as the stacked-vs-single tests)
    for key in ("reserve", "max_positive", "max_negative"):
        np.testing.assert_allclose(getattr(got, key), getattr(want, key),
                                   atol=1e-6 * np.abs(tau).max())
