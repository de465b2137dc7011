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
