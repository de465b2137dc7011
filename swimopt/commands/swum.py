"""``swimopt swum``: SWUM fluid-force utilities.

``swimopt swum drag [--body PATH] --speeds 1.0,1.5,2.0 [--depth M] [--json]``: passive drag
of the body gliding in the streamlined posture (arms overhead, legs extended) along its
long axis, fully submerged with the body axis at ``--depth`` below the surface.
"""
from __future__ import annotations

import argparse
import json
import math

from ..errors import ConfigError

__all__ = ["register"]


def register(subparsers) -> None:
    p = subparsers.add_parser("swum", help="SWUM fluid forces (glide drag)",
                              description="SWUM fluid-force utilities.")
    sub = p.add_subparsers(dest="swum_command", metavar="SUBCOMMAND")
    d = sub.add_parser(
        "drag", help="passive glide drag at given speeds",
        description="Passive drag of the streamlined glide (arms overhead, legs extended), "
        "fully submerged, one row per speed. Coefficients: the Swumsuit sample defaults.")
    d.add_argument("--body", metavar="PATH", default=None,
                   help="project body file (.toml) or Swumsuit body_geometry.dat "
                   "(default: the shipped seed subject, 185 cm, 82 kg)")
    d.add_argument("--speeds", metavar="V1,V2,...", required=True,
                   help="glide speeds in m/s, comma separated")
    d.add_argument("--depth", metavar="M", default="0.5",
                   help="depth of the body axis below the surface in m (default 0.5)")
    d.add_argument("--divl", metavar="N", default="10", help="slices per segment (default 10)")
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.set_defaults(func=_drag)
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])


def _parse_speeds(text: str) -> list[float]:
    out = []
    for tok in text.split(","):
        tok = tok.strip()
        try:
            v = float(tok)
        except ValueError:
            raise ConfigError(f"speed {tok!r} is not a number", where="--speeds",
                              expected="comma-separated speeds in m/s, e.g. 1.0,1.5,2.0") from None
        if not math.isfinite(v) or v < 0:
            raise ConfigError(f"speed {tok!r} is not a finite non-negative number",
                              where="--speeds", expected="speeds >= 0 in m/s")
        out.append(v)
    return out


def _positive(text: str, option: str, kind=float):
    try:
        v = kind(text)
    except ValueError:
        raise ConfigError(f"{text!r} is not a number", where=option) from None
    if not math.isfinite(v) or v <= 0:
        raise ConfigError(f"{text!r} is not positive", where=option,
                          expected="a positive number")
    return v


def _drag(args: argparse.Namespace) -> int:
    speeds = _parse_speeds(args.speeds)
    depth = _positive(args.depth, "--depth")
    divl = _positive(args.divl, "--divl", int)
    from ..body import default_body_path, load_body
    from ..swum import FluidCoefficients, glide_drag

    body = load_body(args.body)
    body_label = str(args.body) if args.body else f"{default_body_path().name} (seed subject)"
    co = FluidCoefficients()
    res = glide_drag(body, speeds, co, depth=depth, divl=divl)
    coeffs = {k: v for k, v in co.to_dict().items()}
    coeffs["divl"] = divl
    coeffs["quadrature"] = "midpoint"
    if args.json:
        print(json.dumps({"speeds_m_s": res["speeds_m_s"], "drag_N": res["drag_N"],
                          "body": body_label, "coefficients": coeffs,
                          "depth_m": depth, "lateral_area_m2": res["lateral_area_m2"],
                          "min_submerged_fraction": res["min_submerged_fraction"]}))
        return 0
    print(f"body: {body_label}: {body.name}, height {body.height:.3f} m, stated mass "
          f"{body.stated_mass:.1f} kg, lateral area {res['lateral_area_m2']:.3f} m^2")
    print(f"coefficients: cn {co.cn:g}, ct {co.ct:g}, ca {co.ca:g}, p {co.p:g}, "
          f"rho {co.rho:g} kg/m^3, g {co.g:g} m/s^2, {divl} slices/segment")
    print(f"depth {depth:g} m; smallest submerged fraction {res['min_submerged_fraction']:.4f}")
    print(f"{'speed (m/s)':>12s} {'drag (N)':>10s}")
    for v, D in zip(res["speeds_m_s"], res["drag_N"]):
        print(f"{v:12.3f} {D:10.3f}")
    return 0
