"""Problem kinds: parsers of their TOML tables and runners producing Results.

Each runner turns a problem's settings into one immutable :class:`swimopt.result.Result`
(schema in :mod:`swimopt.result`); reports read only those.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import Section
from .errors import ConfigError
from .problem import Problem, register_kind, resolve_path
from .result import Result, Series, collect_provenance

__all__ = ["GlideSettings"]


def _body_source(text: str, base: Path, where: str):
    """A body: a shipped name (``seed_subject``), a .toml file or a Swumsuit .dat."""
    from .resources import data_path

    shipped = data_path("bodies", f"{text}.toml")
    if "/" not in text and "." not in text and shipped.exists():
        return shipped
    return resolve_path(text, base, where)


# -- glide drag -------------------------------------------------------------------------

@dataclass(frozen=True)
class GlideSettings:
    """Passive glide drag of a SWUM body at a list of speeds."""

    body: Path
    speeds: tuple[float, ...]
    depth: float = 0.5
    divl: int = 10


def _parse_glide(sec: Section, base: Path) -> GlideSettings:
    body = _body_source(sec.get("body", str, "seed_subject"), base, sec._path("body"))
    speeds = sec.get("speeds", list)
    if not speeds or not all(isinstance(v, (int, float)) and v >= 0 for v in speeds):
        raise ConfigError("speeds must be a non-empty list of non-negative numbers",
                          where=sec._path("speeds"), expected="e.g. [1.0, 1.5, 2.0] (m/s)")
    depth = sec.get("depth", float, 0.5, positive=True)
    divl = sec.get("divl", int, 10)
    if divl < 1:
        raise ConfigError(f"divl = {divl}", where=sec._path("divl"), expected="≥ 1")
    return GlideSettings(body=body, speeds=tuple(float(v) for v in speeds), depth=depth,
                         divl=divl)


def _run_glide(problem: Problem, progress) -> Result:
    from .body import load_body
    from .swum import FluidCoefficients, glide_drag

    s: GlideSettings = problem.settings
    body = load_body(s.body)
    coeffs = FluidCoefficients()
    progress(f"glide drag of {s.body.name} at {len(s.speeds)} speeds")
    out = glide_drag(body, s.speeds, coeffs, depth=s.depth, divl=s.divl)
    speeds = np.asarray(s.speeds, float)
    return Result(
        kind="glide_drag", name=problem.name, time=np.zeros(0),
        series={"speed": Series(speeds, ("speed",), "m/s"),
                "drag": Series(np.asarray(out["drag_N"]), ("drag",), "N"),
                "vertical_force": Series(np.asarray(out["vertical_N"]), ("vertical",), "N")},
        scalars={"depth": (s.depth, "m"),
                 "lateral_area": (float(out["lateral_area_m2"]), "m^2"),
                 "min_submerged_fraction": (float(out["min_submerged_fraction"]), "1"),
                 "body_mass": (float(body.mass(coeffs.rho)), "kg"),
                 "body_volume": (float(body.volume), "m^3")},
        provenance=collect_provenance(problem.text, {"body": s.body}),
        solver={"coefficients": coeffs.to_dict(), "divl": s.divl})


register_kind("glide_drag", _parse_glide, _run_glide,
              "passive drag of the streamlined glide at given speeds")


# -- breaststroke kick: forward simulation + static optimisation with SWUM loads ---------

@dataclass(frozen=True)
class KickSettings:
    """Static optimisation of the default kick on the default swimmer (SWUM loads)."""

    model: str = "swimmer"
    cycle_time: float = 1.2
    cycles: int = 8
    steps_per_cycle: int = 60
    initial_speed: float = 0.8
    criteria: tuple[str, ...] = ("squared", "minmax")
    reserves: float = 1.0
    passive_joint_resistance: bool = False
    passive_fiber_forces: bool = True


def _parse_kick(sec: Section, base: Path) -> KickSettings:
    from .recruitment import parse_criterion

    crit = sec.get("criteria", list, ["squared", "minmax"])
    if not crit or not all(isinstance(c, str) for c in crit):
        raise ConfigError("criteria must be a non-empty list of names",
                          where=sec._path("criteria"),
                          expected='e.g. ["squared", "minmax", "power:3"]')
    for c in crit:
        parse_criterion(c, where=sec._path("criteria"))
    cycles = sec.get("cycles", int, 8)
    steps = sec.get("steps_per_cycle", int, 60)
    if cycles < 2 or steps < 10:
        raise ConfigError(f"cycles = {cycles}, steps_per_cycle = {steps}", where=sec.where,
                          expected="cycles ≥ 2 and steps_per_cycle ≥ 10")
    return KickSettings(model=sec.get("model", str, "swimmer"),
                        cycle_time=sec.get("cycle_time", float, 1.2, positive=True),
                        cycles=cycles, steps_per_cycle=steps,
                        initial_speed=sec.get("initial_speed", float, 0.8),
                        criteria=tuple(crit),
                        reserves=sec.get("reserves", float, 1.0, positive=True),
                        passive_joint_resistance=sec.get("passive_joint_resistance", bool,
                                                         False),
                        passive_fiber_forces=sec.get("passive_fiber_forces", bool, True))


# Segments whose fluid forces the seed paper reports (its Fig. 8), right side.
_SEED_SEGMENTS = ("right_thigh", "right_shank", "right_upper_arm", "right_forearm",
                  "right_foot", "right_hand")


def _run_kick(problem: Problem, progress) -> Result:
    from . import breaststroke as bs
    from . import static
    from .body import SEGMENT_NAMES
    from .model import load_model
    from .recruitment import parse_criterion

    s: KickSettings = problem.settings
    model = load_model(s.model)
    if getattr(model, "swum", None) is None:
        raise ConfigError(f"model {s.model!r} carries no SWUM body",
                          where=f"{problem.path.name}: breaststroke_kick.model",
                          hint="use a swimmer bundle (data/models/swimmer)")
    if s.passive_joint_resistance:
        from .passive import default_passive_moments

        model.add_passive(default_passive_moments(model.skeleton))
    progress(f"forward simulation: {s.cycles} cycles of {s.cycle_time:g} s")
    sim = bs.simulate_kick(s.cycle_time, s.cycles, s.steps_per_cycle, s.initial_speed,
                           model=model)
    t, q, qd, qdd = bs.last_cycle(sim)
    speeds = [c["mean_speed_m_s"] for c in sim.cycles]
    progress("cycle speeds (m/s): " + " ".join(f"{v:.3f}" for v in speeds))
    loads, F, p, base = bs.fluid_loads(sim, q, qd, qdd)
    progress("building the static-optimisation frames (muscle paths at every frame)")
    fn = static.prepare(model, False)
    sf = static.build_recruitment_frames(
        model, t, q, qd, qdd, loads, reserves=s.reserves, functions=fn,
        ignore_passive_fiber_force=not s.passive_fiber_forces)
    fr = sf.frames
    m = fr.n_muscles
    series = {
        "q": Series(q, tuple(model.coordinates), "rad or m"),
        "u": Series(qd, tuple(model.coordinates), "rad/s or m/s"),
        "generalized_forces": Series(sf.tau, fr.coordinates, "N m or N"),
        "base_residual": Series(base, bs.BASE, "N m or N"),
        "fluid/Fx": Series(F[:, 0, :], SEGMENT_NAMES, "N"),
        "fluid/Fy": Series(F[:, 2, :], SEGMENT_NAMES, "N"),
        "fluid/Fvertical": Series(F[:, 1, :], SEGMENT_NAMES, "N"),
    }
    pts, labels = bs.stick_points(model, q)
    series["stick_figure"] = Series(pts, labels, "m")
    alab, acol = [], []
    for seg in _SEED_SEGMENTS:
        k = SEGMENT_NAMES.index(seg)
        for c, arr in (("px", p[:, 0, k]), ("py", p[:, 1, k]), ("pz", p[:, 2, k]),
                       ("fx", F[:, 0, k]), ("fy", F[:, 1, k]), ("fz", F[:, 2, k])):
            alab.append(f"{seg}_{c}")
            acol.append(arr)
    series["fluid_arrows"] = Series(np.stack(acol, 1), tuple(alab), "m (p), N (f)")
    scalars = {
        "cycle_time": (s.cycle_time, "s"),
        "mean_speed": (speeds[-1], "m/s"),
        "mean_speed_change_last_cycles": (abs(speeds[-1] - speeds[-2]) / speeds[-1], "1"),
        "propulsive_efficiency": (sim.cycles[-1]["efficiency"], "1"),
        "propulsive_efficiency_positive_power": (sim.cycles[-1]["efficiency_positive"], "1"),
        "thrust": (sim.cycles[-1]["thrust_N"], "N"),
        "joint_power": (sim.cycles[-1]["power_W"], "W"),
        "max_pelvis_residual": (float(np.abs(base).max()), "N m or N"),
    }
    for seg in _SEED_SEGMENTS:
        k = SEGMENT_NAMES.index(seg)
        scalars[f"peak_fluid_force/{seg}"] = (float(np.abs(F[:, [0, 2], k]).max()), "N")
    for coord in ("hip_flexion_r", "knee_angle_r", "ankle_angle_r"):
        if coord in fr.coordinates:
            col = sf.tau[:, fr.coordinates.index(coord)]
            scalars[f"peak_moment/{coord}/max"] = (float(col.max()), "N m")
            scalars[f"peak_moment/{coord}/min"] = (float(col.min()), "N m")
    solver = {"criteria": list(s.criteria), "reserves": s.reserves,
              "cycle_speeds_m_s": speeds, "kinds": list(sf.kinds)}
    for c in s.criteria:
        crit = parse_criterion(c)
        progress(f"static optimisation, criterion {crit.label}")
        sol = static.solve_frames(fr, crit)
        key = crit.label.replace(":", "_")
        series[f"{key}/activations"] = Series(sol.x[:, :m], fr.actuators[:m], "1")
        series[f"{key}/reserve_controls"] = Series(sol.x[:, m:], fr.actuators[m:], "1")
        forces = sf.force_per_control * sol.x + sf.passive
        series[f"{key}/forces"] = Series(forces, fr.actuators, "N or N m")
        series[f"{key}/residual"] = Series(sol.residual, ("max_abs_equilibrium_residual",),
                                           "N m or N")
        series[f"{key}/beta"] = Series(sol.beta, ("max_muscle_activation",), "1")
        scalars[f"{key}/max_residual"] = (float(sol.residual.max()), "N m or N")
        scalars[f"{key}/n_infeasible"] = (float(np.sum(~sol.feasible)), "1")
        scalars[f"{key}/peak_activation"] = (float(sol.beta.max()), "1")
        solver[f"{key}/status"] = sorted(set(sol.status))
    return Result(kind="breaststroke_kick", name=problem.name, time=t, series=series,
                  scalars=scalars,
                  provenance=collect_provenance(problem.text, {}), solver=solver)


register_kind("breaststroke_kick", _parse_kick, _run_kick,
              "static optimisation of the default kick with SWUM fluid loads")
