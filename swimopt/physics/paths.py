"""Geometry paths of OpenSim muscles: path points, wrapping, lengths and moment arms.

A :class:`GeometryPath` is the immutable value of an OpenSim ``<GeometryPath>``: its
points (:class:`PathPoint`, :class:`ConditionalPathPoint`, :class:`MovingPathPoint`) and
its wraps (:class:`PathWrap` over a :class:`WrapCylinder`, :class:`WrapSphere` or
:class:`WrapEllipsoid`). :func:`path_length` turns it into a casadi expression of the
generalized coordinates, built from the body poses of
``swimopt.physics.multibody.frame_transforms``; :func:`moment_arms` and
:func:`lengthening_speed` differentiate that expression by AD
(``r = -dl/dq``, ``dl/dt = dl/dq qdot``).

Notation: ground G; a body frame B has rotation ``R_B`` (body -> ground) and origin
``p_B`` (in ground). A wrap object W is fixed in its body with ``translation`` t (m, in
B) and body-fixed X-Y-Z ``xyz_body_rotation`` (rad): a point x_W in W is
``x_B = R_W x_W + t``. Lengths in m, angles in rad.

What is reproduced from OpenSim 4.6 (``OpenSim/Simulation/Model/GeometryPath.cpp``,
``OpenSim/Simulation/Wrap/*.cpp``), operation by operation:

* the active points: ConditionalPathPoint active iff ``range[0] - 1e-5 <= q <=
  range[1] + 1e-5``; MovingPathPoint location ``f_x(clamp(q_x))`` etc., with the
  coordinate clamped to its range (pass ``coordinate_ranges``);
* ``applyWrapObjects``: every PathWrap, in order, tries each path segment of its
  ``range`` (1-based PathPointSet indices, -1 = first/last, inactive points skipped as
  OpenSim does); a "mandatory" wrap (the straight line hits the object) is taken at
  once, otherwise the "wrapped" segment with the least length change; with two or more
  wraps the whole pass is repeated up to 8 times until the length changes by less than
  0.5 mm, including OpenSim's swap of the first two objects;
* the wrap algorithms with their quadrant rules (``quadrant`` +x, -y, ...: the side of
  the object the path may touch) and tangent-point geometry: the cylinder's helical
  (spiral) arc with the apex-plane correction and, when a path has more than one wrap,
  OpenSim's iterative tangent-point adjustment (1.5 x the tangency error, threshold
  0.1 deg, the wrap point one 2-mm segment from the tangent point, at most 100 steps);
  the sphere's great-circle arc; the ellipsoid's hybrid / midpoint / axial wrapping
  plane, Levenberg-Marquardt tangent points and the polygonal arc of 1-mm chords.

OpenSim 4.6 behaviours reproduced on purpose because the results depend on them (each
was found by a mismatch against OpenSim 4.6 and is covered by tests/test_paths.py):

* the cylinder's swept angle is ``atan2`` about +z and a long (far-side) wrap takes
  ``2 pi - theta``, so a far-side wrap whose short way is clockwise sweeps
  ``2 pi + |theta|``; the sphere's far-side arc is negative, ``-R (2 pi - angle)``;
* in the cylinder adjustment, the wrap point used for r2 is built from the r1 adjusted
  in the same step (OpenSim's lambda captures r1 by reference);
* with two or more wraps, OpenSim's ground locations of the wrap points (used for the
  straight segments and for the length change that picks the segment) are cached when
  first read (Point::getLocationInGround) and not refreshed by later passes, while the
  arc lengths and the points the wrap algorithm sees are: the wrap points keep the
  location of the first pass whose path contains them (see :func:`_wrapped_length`).

How the discrete decisions become casadi expressions: which points are active, which
segment a wrap lands on, and the order of the wraps along the path form a finite set of
path *configurations*. Each configuration is evaluated with Python control flow (it is
static), its weight is a product of ``if_else`` indicators (exactly 0 or 1), and the
length is the weighted sum. The value is therefore exact, and the derivative is the
derivative of the active configuration (AD through ``if_else``): correct almost
everywhere, undefined where a decision switches. Non-smooth places (documented for
optimisation): ConditionalPathPoint switches (length kink, moment-arm jump), wrap
contact on/off (the length is C1 for an unconstrained cylinder or sphere, but the
quadrant rules, the length truncation of cylinders and the choice of the segment are
not), the integer number of 2-mm/1-mm segments in the cylinder adjustment and the
ellipsoid arc (jumps of ~1e-9 m), the ellipsoid's blend switches (MU_BLEND_MIN/MAX, SV
boundary) and the 0.5-mm stopping rule of the passes over several wraps.

Smooth ConditionalPathPoint (``smooth=True``): the indicator of ``lo <= q <= hi`` is
replaced by ``s((q - lo)/w) s((hi - q)/w)`` with ``s(x) = (1 + tanh(x)) / 2`` and width
``w = smooth_width`` (default :data:`SMOOTH_WIDTH` = 0.01 rad, 0.57 deg). At a distance
d from a switch the weight differs from the exact one by ``(1 - tanh(d/w))/2`` (< exp(-2
d/w): 0.12 at d = w, 2.5e-3 at 3w, 4.5e-5 at 5w), times the length difference of the two
neighbouring paths; at the switch the length is their mean. The OpenSim tolerance 1e-5 is
kept in lo/hi. Everything else stays exact.

Cost: a path with one wrap costs one kernel per candidate segment (~500 SX instructions
for a cylinder). A path with n >= 2 wraps repeats the passes 8 times over up to ~10
configurations (two wraps: ~220 kernel calls), each cylinder kernel holding the
unrolled adjustment (~19k instructions at ``tangent_iterations=100``); those kernels are
kept as call nodes (``never_inline``) so that SX graphs stay small (Rajagopal gastrocnemius:
~54k instructions in the graph), but one evaluation still executes ~4M instructions.
Lower ``tangent_iterations`` trades exactness for speed (20 steps: < 3e-5 m on the
two-wrap test paths).

What is not exact:

* WrapEllipsoid is evaluated by a NumPy port of OpenSim's iterative algorithm (the fan of
  298 closest-point solves and the LM tangent solver do not fit a casadi graph); in
  casadi it is a ``casadi.Callback`` (MX only) whose derivatives are central finite
  differences (casadi's), so its moment arms are accurate to ~1e-8 m away from the
  discontinuities listed above.
* A path with two or more wraps of which one is a WrapEllipsoid (OpenSim's Arm26
  TRIlong: an ellipsoid and two cylinders) is one numeric ``casadi.Callback``
  (:class:`_NumericPath`): the configurations above are followed with the state's
  values, dropping those of weight 0, so a state costs a few kernel calls per pass
  instead of the whole graph (three wraps: ~100 configurations and ~3000 kernel calls
  over the eight passes, every one evaluated at every state: minutes per state with
  the ellipsoid's finite differences). Its derivatives are central differences of step
  1e-6 along the requested directions (restricted to the coordinates the path depends
  on); the lengths are those of the graph, the moment arms accurate to ~1e-8 m.
* The sphere's degenerate case (the muscle line exactly through the centre, where
  OpenSim reuses its previous-call state) gives NaN.
* WrapTorus, WrapDoubleCylinderObst, WrapSphereObst, WrapCylinderObst and any other wrap
  type are rejected by :func:`parse_wrap_object` with a ModelError naming the element.
* OpenSim 4.6 requires the three coordinates of a MovingPathPoint to be the same; this
  module accepts any (a superset).
"""
from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence, Union

import casadi as ca
import numpy as np

from ..core import lifecycle
from ..core.errors import ModelError

__all__ = [
    "PathPoint",
    "ConditionalPathPoint",
    "MovingPathPoint",
    "WrapObject",
    "WrapCylinder",
    "WrapSphere",
    "WrapEllipsoid",
    "PathWrap",
    "GeometryPath",
    "SMOOTH_WIDTH",
    "CONDITIONAL_TOLERANCE",
    "parse_wrap_object",
    "parse_geometry_path",
    "path_length",
    "path_lengths",
    "moment_arms",
    "lengthening_speed",
    "path_kinematics_function",
    "rigid_root_coordinates",
    "ellipsoid_wrap_numeric",
]

Expr = Union[ca.SX, ca.MX]

#: Default width (rad or m, in the coordinate's unit) of the smooth ConditionalPathPoint.
SMOOTH_WIDTH = 0.01
#: OpenSim's tolerance on the ConditionalPathPoint range (ConditionalPathPoint.cpp).
CONDITIONAL_TOLERANCE = 1e-5

# WrapObject::WrapAction (OpenSim/Simulation/Wrap/WrapObject.h)
_NOWRAP, _INSIDE, _WRAPPED, _MANDATORY = 0, 1, 2, 3
# GeometryPath::applyWrapObjects: repeat while the length changes by >= 0.5 mm
_WRAP_LENGTH_TOL = 0.0005
# WrapCylinder.cpp
_CYL_TANGENCY = 0.1 * math.pi / 180.0
_CYL_SEGMENT = 0.002
_CYL_MAX_ITER = 100
# WrapMath.cpp
_LINE_EPSILON = 0.00001
# SimmMacros.h
_ROUNDOFF = 0.0000000000002


# ============================================================================ records
def _value(x):
    if isinstance(x, np.ndarray):
        return ("array", x.shape, tuple(x.ravel().tolist()))
    if isinstance(x, Mapping):
        return tuple(sorted((k, _value(v)) for k, v in x.items()))
    if isinstance(x, (tuple, list)):
        return tuple(_value(v) for v in x)
    return x


class _Value:
    """Value equality and hashing for the frozen records (their arrays compared by
    value; the display-only ``appearance`` ignored)."""

    def _key(self):
        return (type(self).__name__,) + tuple(
            _value(getattr(self, f)) for f in self.__dataclass_fields__ if f != "appearance")

    def __eq__(self, other):
        return type(other) is type(self) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key())


def _v3(v, what: str, where: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ModelError(f"{what} must be 3 finite numbers, got {v!r}", where=where)
    return a


@dataclass(frozen=True, eq=False)
class PathPoint(_Value):
    """Point fixed in ``frame`` (a body name; ``location`` (3,) m in that body).

    ``frame_path`` keeps the socket text of the file (``/bodyset/femur_r``) for export.
    """

    name: str
    frame: str
    location: np.ndarray
    frame_path: str = ""

    tag = "PathPoint"

    def __post_init__(self):
        object.__setattr__(self, "location", _v3(self.location, "location", self.name))
        if not self.frame_path:
            object.__setattr__(self, "frame_path", _frame_socket(self.frame))

    @property
    def coordinates(self) -> tuple[str, ...]:
        return ()


@dataclass(frozen=True, eq=False)
class ConditionalPathPoint(PathPoint):
    """PathPoint active only while ``coordinate`` lies in ``range`` (rad or m), with
    OpenSim's tolerance :data:`CONDITIONAL_TOLERANCE` on both ends."""

    coordinate: str = ""
    range: tuple[float, float] = (0.0, 0.0)
    coordinate_path: str = ""

    tag = "ConditionalPathPoint"

    def __post_init__(self):
        super().__post_init__()
        lo, hi = (float(x) for x in self.range)
        object.__setattr__(self, "range", (lo, hi))
        if not self.coordinate_path and self.coordinate:
            object.__setattr__(self, "coordinate_path", self.coordinate)

    @property
    def coordinates(self) -> tuple[str, ...]:
        return (self.coordinate,) if self.coordinate else ()


@dataclass(frozen=True, eq=False)
class MovingPathPoint(PathPoint):
    """Point whose location in ``frame`` is ``(f_x(q_x), f_y(q_y), f_z(q_z))``.

    ``x_location`` etc. are ``swimopt.physics.functions.Function`` values of the coordinates
    ``x_coordinate`` etc. (clamped to the coordinate range as OpenSim does); a missing
    coordinate evaluates its function at 0, a missing function is the constant 0 (the
    corresponding ``location`` entry then holds 0). ``location`` is unused otherwise.
    """

    x_location: Any = None
    y_location: Any = None
    z_location: Any = None
    x_coordinate: str = ""
    y_coordinate: str = ""
    z_coordinate: str = ""
    coordinate_paths: tuple[str, str, str] = ("", "", "")

    tag = "MovingPathPoint"

    @property
    def coordinates(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(c for c in (self.x_coordinate, self.y_coordinate,
                                               self.z_coordinate) if c))


_QUADRANTS = {"-x": (0, -1), "x": (0, 1), "+x": (0, 1), "-y": (1, -1), "y": (1, 1),
              "+y": (1, 1), "-z": (2, -1), "z": (2, 1), "+z": (2, 1), "all": (None, 0),
              "unassigned": (None, 0)}


@dataclass(frozen=True, eq=False)
class WrapObject(_Value):
    """Base of the wrap objects: ``name``, ``body`` it is fixed in, ``translation`` (3,) m
    and ``xyz_body_rotation`` (3,) rad of its frame in the body, ``quadrant`` ('all',
    '+x', '-y', ...) and ``active``. ``appearance`` keeps the XML of <Appearance>."""

    name: str
    body: str
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    xyz_body_rotation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    quadrant: str = "all"
    active: bool = True
    appearance: str | None = field(default=None, compare=False, repr=False)

    tag = "WrapObject"

    def __post_init__(self):
        where = f"{self.tag} {self.name}"
        object.__setattr__(self, "translation", _v3(self.translation, "translation",
                                                    where))
        object.__setattr__(self, "xyz_body_rotation",
                           _v3(self.xyz_body_rotation, "xyz_body_rotation", where))
        q = str(self.quadrant).strip()
        if q.lower() not in _QUADRANTS or (len(q) > 1 and q[-1] not in "xyzXYZ"
                                           and q.lower() not in ("all", "unassigned")):
            raise ModelError(f"quadrant {self.quadrant!r} of wrap object {self.name} is "
                             "not valid", where=where,
                             expected="all, x, +x, -x, y, +y, -y, z, +z or -z")

    @property
    def wrap_axis(self) -> tuple[int | None, int]:
        """(axis index or None, sign +1/-1, 0 for 'all'), OpenSim's _wrapAxis/_wrapSign."""
        return _QUADRANTS[str(self.quadrant).strip().lower()]

    def rotation(self) -> np.ndarray:
        """(3, 3) rotation wrap frame -> body (body-fixed X-Y-Z)."""
        a, b, c = self.xyz_body_rotation
        rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)],
                       [0, math.sin(a), math.cos(a)]])
        ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0],
                       [-math.sin(b), 0, math.cos(b)]])
        rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0],
                       [0, 0, 1]])
        return rx @ ry @ rz

    def _dims_xml(self, elem: ET.Element) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_xml(self) -> ET.Element:
        """OpenSim 4.x element (for a body's <WrapObjectSet><objects>)."""
        e = ET.Element(self.tag, name=self.name)
        ET.SubElement(e, "active").text = "true" if self.active else "false"
        ET.SubElement(e, "xyz_body_rotation").text = _fmt(self.xyz_body_rotation)
        ET.SubElement(e, "translation").text = _fmt(self.translation)
        ET.SubElement(e, "quadrant").text = str(self.quadrant)
        if self.appearance:
            e.append(ET.fromstring(self.appearance))
        self._dims_xml(e)
        return e


@dataclass(frozen=True, eq=False)
class WrapCylinder(WrapObject):
    """Cylinder of ``radius`` (m) and ``length`` (m) along the wrap frame's z axis,
    centred at its origin."""

    radius: float = 1.0
    length: float = 1.0

    tag = "WrapCylinder"

    def __post_init__(self):
        super().__post_init__()
        if not (self.radius > 0 and self.length > 0 and math.isfinite(self.radius)
                and math.isfinite(self.length)):
            raise ModelError(f"WrapCylinder {self.name}: radius {self.radius} and length "
                             f"{self.length} must be positive", where=self.name)

    def _dims_xml(self, e):
        ET.SubElement(e, "radius").text = repr(float(self.radius))
        ET.SubElement(e, "length").text = repr(float(self.length))


@dataclass(frozen=True, eq=False)
class WrapSphere(WrapObject):
    """Sphere of ``radius`` (m) centred at the wrap frame's origin."""

    radius: float = 1.0

    tag = "WrapSphere"

    def __post_init__(self):
        super().__post_init__()
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise ModelError(f"WrapSphere {self.name}: radius {self.radius} must be "
                             "positive", where=self.name)

    def _dims_xml(self, e):
        ET.SubElement(e, "radius").text = repr(float(self.radius))


@dataclass(frozen=True, eq=False)
class WrapEllipsoid(WrapObject):
    """Ellipsoid with semi-axes ``dimensions`` (3,) m along the wrap frame's axes."""

    dimensions: np.ndarray = field(default_factory=lambda: np.ones(3))

    tag = "WrapEllipsoid"

    def __post_init__(self):
        super().__post_init__()
        d = _v3(self.dimensions, "dimensions", self.name)
        if np.any(d <= 0):
            raise ModelError(f"WrapEllipsoid {self.name}: dimensions {d} must be "
                             "positive", where=self.name)
        object.__setattr__(self, "dimensions", d)

    def _dims_xml(self, e):
        ET.SubElement(e, "dimensions").text = _fmt(self.dimensions)


_METHODS = {"hybrid": "hybrid", "midpoint": "midpoint", "axial": "axial",
            "unassigned": "hybrid"}


@dataclass(frozen=True)
class PathWrap:
    """Wrapping of a path over ``wrap_object`` (its name) with ``method`` ('hybrid',
    'midpoint', 'axial'; only the ellipsoid uses it) over the 1-based PathPointSet
    index ``range`` (-1 = from the first / to the last point)."""

    wrap_object: str
    method: str = "hybrid"
    range: tuple[int, int] = (-1, -1)
    name: str = ""

    def to_xml(self) -> ET.Element:
        e = ET.Element("PathWrap", name=self.name) if self.name else ET.Element(
            "PathWrap")
        ET.SubElement(e, "wrap_object").text = self.wrap_object
        ET.SubElement(e, "method").text = self.method
        ET.SubElement(e, "range").text = f"{self.range[0]} {self.range[1]}"
        return e


@dataclass(frozen=True, eq=False)
class GeometryPath(_Value):
    """An OpenSim GeometryPath: ``points`` in path order, ``wraps`` in PathWrapSet order
    and the ``wrap_objects`` they use (name -> object). ``appearance`` keeps the XML of
    the path's <Appearance> for export."""

    points: tuple
    wraps: tuple = ()
    wrap_objects: Mapping[str, WrapObject] = field(default_factory=dict)
    name: str = "geometrypath"
    appearance: str | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "points", tuple(self.points))
        object.__setattr__(self, "wraps", tuple(self.wraps))
        if len(self.points) < 2:
            raise ModelError(f"a GeometryPath needs at least 2 path points, got "
                             f"{len(self.points)}", where=self.name)
        for w in self.wraps:
            if w.wrap_object not in self.wrap_objects:
                raise ModelError(f"PathWrap refers to unknown wrap object "
                                 f"{w.wrap_object!r}", where=self.name,
                                 expected="one of " + ", ".join(self.wrap_objects))

    @property
    def coordinates(self) -> tuple[str, ...]:
        """Names of the coordinates the points depend on directly (conditional, moving)."""
        return tuple(dict.fromkeys(c for p in self.points for c in p.coordinates))

    @property
    def bodies(self) -> tuple[str, ...]:
        out = [p.frame for p in self.points]
        out += [self.wrap_objects[w.wrap_object].body for w in self.wraps]
        return tuple(dict.fromkeys(out))

    def to_xml(self) -> ET.Element:
        """OpenSim 4.x ``<GeometryPath>`` element."""
        e = ET.Element("GeometryPath", name=self.name)
        pps = ET.SubElement(e, "PathPointSet")
        objs = ET.SubElement(pps, "objects")
        for p in self.points:
            objs.append(_point_xml(p))
        ET.SubElement(pps, "groups")
        pws = ET.SubElement(e, "PathWrapSet")
        wobjs = ET.SubElement(pws, "objects")
        for w in self.wraps:
            wobjs.append(w.to_xml())
        ET.SubElement(pws, "groups")
        if self.appearance:
            e.append(ET.fromstring(self.appearance))
        return e


# ============================================================================ XML
def _fmt(v) -> str:
    return " ".join(repr(float(x)) for x in np.asarray(v, dtype=float).reshape(-1))


def _frame_socket(frame: str) -> str:
    return "/ground" if frame == "ground" else f"/bodyset/{frame}"


def _last(path: str) -> str:
    return path.strip().rstrip("/").split("/")[-1]


def _numbers(elem: ET.Element, tag: str, n: int, where: str, default=None):
    child = elem.find(tag)
    if child is None or child.text is None or not child.text.strip():
        if default is not None:
            return default
        raise ModelError(f"missing <{tag}>", where=where, expected=f"{n} numbers")
    try:
        vals = [float(x) for x in child.text.split()]
    except ValueError:
        raise ModelError(f"<{tag}> is not numeric: {child.text.strip()!r}", where=where,
                         expected=f"{n} numbers") from None
    if len(vals) != n:
        raise ModelError(f"<{tag}> has {len(vals)} numbers", where=where,
                         expected=f"{n} numbers")
    return vals


def _text(elem: ET.Element, tags: Sequence[str], default: str = "") -> str:
    for t in tags:
        c = elem.find(t)
        if c is not None and c.text is not None and c.text.strip():
            return c.text.strip()
    return default


def _appearance(elem: ET.Element) -> str | None:
    a = elem.find("Appearance")
    return ET.tostring(a, encoding="unicode") if a is not None else None


_UNSUPPORTED_WRAPS = ("WrapTorus", "WrapCylinderObst", "WrapSphereObst",
                      "WrapDoubleCylinderObst", "ContactGeometry")


def parse_wrap_object(elem: ET.Element, body: str, where: str) -> WrapObject:
    """Read a ``<WrapCylinder>``, ``<WrapSphere>`` or ``<WrapEllipsoid>`` of ``body``.

    Raises
    ------
    ModelError
        For any other element (WrapTorus, the *Obst types, ...) naming the element and
        ``where``, and for missing or non-positive dimensions.
    """
    tag = elem.tag
    name = elem.get("name", "")
    loc = f"{where}/{tag}[{name}]"
    if tag not in ("WrapCylinder", "WrapSphere", "WrapEllipsoid"):
        raise ModelError(f"wrap object type <{tag} name={name!r}> is not supported",
                         where=loc, expected="WrapCylinder, WrapSphere or WrapEllipsoid",
                         hint="replace it by a supported wrap object or remove it from "
                              "the PathWrapSets that use it")
    active = _text(elem, ["active"], "true").lower() not in ("false", "0")
    common = dict(name=name, body=body,
                  translation=_numbers(elem, "translation", 3, loc, [0.0, 0.0, 0.0]),
                  xyz_body_rotation=_numbers(elem, "xyz_body_rotation", 3, loc,
                                             [0.0, 0.0, 0.0]),
                  quadrant=_text(elem, ["quadrant"], "all"), active=active,
                  appearance=_appearance(elem))
    try:
        if tag == "WrapCylinder":
            return WrapCylinder(radius=_numbers(elem, "radius", 1, loc, [1.0])[0],
                                length=_numbers(elem, "length", 1, loc, [1.0])[0],
                                **common)
        if tag == "WrapSphere":
            return WrapSphere(radius=_numbers(elem, "radius", 1, loc, [1.0])[0],
                              **common)
        return WrapEllipsoid(dimensions=_numbers(elem, "dimensions", 3, loc), **common)
    except ModelError as exc:
        if exc.where == loc:
            raise
        raise ModelError(exc.what, where=loc, expected=exc.expected,
                         hint=exc.hint) from None


def _parse_point(elem: ET.Element, where: str):
    tag = elem.tag
    name = elem.get("name", "")
    loc = f"{where}/{tag}[{name}]"
    if tag not in ("PathPoint", "ConditionalPathPoint", "MovingPathPoint"):
        raise ModelError(f"path point type <{tag} name={name!r}> is not supported",
                         where=loc,
                         expected="PathPoint, ConditionalPathPoint or MovingPathPoint")
    fpath = _text(elem, ["socket_parent_frame", "body", "parent_frame"])
    if not fpath:
        raise ModelError("path point without a parent frame", where=loc,
                         expected="<socket_parent_frame>")
    frame = _last(fpath)
    if tag == "PathPoint":
        return PathPoint(name, frame, _numbers(elem, "location", 3, loc), fpath)
    if tag == "ConditionalPathPoint":
        cpath = _text(elem, ["socket_coordinate", "coordinate", "coordinate_name"])
        if not cpath:
            raise ModelError("ConditionalPathPoint without a coordinate", where=loc,
                             expected="<socket_coordinate>")
        rng = _numbers(elem, "range", 2, loc)
        return ConditionalPathPoint(name, frame, _numbers(elem, "location", 3, loc),
                                    fpath, coordinate=_last(cpath), range=tuple(rng),
                                    coordinate_path=cpath)
    from .functions import parse_function  # FUNCTIONS' module; imported when needed

    funcs, coords, cpaths = [], [], []
    for ax in "xyz":
        fe = elem.find(f"{ax}_location")
        if fe is None:
            funcs.append(None)
        else:
            funcs.append(parse_function(fe, f"{loc}/{ax}_location"))
        cp = _text(elem, [f"socket_{ax}_coordinate", f"{ax}_coordinate",
                          f"{ax}Coordinate"])
        cpaths.append(cp)
        coords.append(_last(cp) if cp else "")
    loc3 = _numbers(elem, "location", 3, loc, [0.0, 0.0, 0.0])
    return MovingPathPoint(name, frame, loc3, fpath, x_location=funcs[0],
                           y_location=funcs[1], z_location=funcs[2],
                           x_coordinate=coords[0], y_coordinate=coords[1],
                           z_coordinate=coords[2], coordinate_paths=tuple(cpaths))


def _point_xml(p) -> ET.Element:
    e = ET.Element(p.tag, name=p.name)
    ET.SubElement(e, "socket_parent_frame").text = p.frame_path or _frame_socket(p.frame)
    if isinstance(p, MovingPathPoint):
        for ax, f, c, cp in zip("xyz", (p.x_location, p.y_location, p.z_location),
                                (p.x_coordinate, p.y_coordinate, p.z_coordinate),
                                p.coordinate_paths):
            if c:
                ET.SubElement(e, f"socket_{ax}_coordinate").text = cp or c
            if f is not None:
                fe = ET.SubElement(e, f"{ax}_location")
                fe.append(f.to_xml())
        return e
    ET.SubElement(e, "location").text = _fmt(p.location)
    if isinstance(p, ConditionalPathPoint):
        ET.SubElement(e, "socket_coordinate").text = p.coordinate_path or p.coordinate
        ET.SubElement(e, "range").text = _fmt(p.range)
    return e


def parse_geometry_path(elem: ET.Element, wrap_objects: Mapping[str, WrapObject],
                        where: str) -> GeometryPath:
    """Read a ``<GeometryPath>`` element.

    Parameters
    ----------
    elem : Element
        The <GeometryPath> element (OpenSim 4.x; 3.x point tags are accepted).
    wrap_objects : mapping
        All wrap objects of the model by name (from :func:`parse_wrap_object`); the
        path keeps those its PathWraps use.
    where : str
        Location for error messages.
    """
    loc = f"{where}/GeometryPath"
    pts_parent = elem.find("PathPointSet/objects")
    if pts_parent is None:
        pts_parent = elem.find("PathPointSet")
    points = [] if pts_parent is None else [
        _parse_point(c, f"{loc}/PathPointSet") for c in pts_parent
        if isinstance(c.tag, str)]
    wraps, used = [], {}
    wp = elem.find("PathWrapSet/objects")
    for c in ([] if wp is None else wp):
        if not isinstance(c.tag, str):
            continue
        wloc = f"{loc}/PathWrapSet/{c.tag}[{c.get('name', '')}]"
        if c.tag != "PathWrap":
            raise ModelError(f"<{c.tag}> in a PathWrapSet is not supported", where=wloc,
                             expected="PathWrap")
        wo = _text(c, ["wrap_object"])
        if wo not in wrap_objects:
            raise ModelError(f"PathWrap uses wrap object {wo!r}, which is not defined "
                             "or not supported", where=wloc,
                             expected="a WrapCylinder, WrapSphere or WrapEllipsoid of "
                                      "some body's WrapObjectSet")
        method = _text(c, ["method"], "hybrid")
        if method.lower() not in _METHODS:
            raise ModelError(f"wrapping method {method!r} is not valid", where=wloc,
                             expected="hybrid, midpoint or axial")
        rng = _numbers(c, "range", 2, wloc, [-1.0, -1.0])
        wraps.append(PathWrap(wo, _METHODS[method.lower()],
                              (int(rng[0]), int(rng[1])), c.get("name", "")))
        used[wo] = wrap_objects[wo]
    try:
        return GeometryPath(tuple(points), tuple(wraps), used,
                            elem.get("name", "geometrypath"), _appearance(elem))
    except ModelError as exc:
        raise ModelError(exc.what, where=loc, expected=exc.expected) from None


# ============================================================================ geometry
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0])


def _norm(a):
    return ca.sqrt(_dot(a, a))


def _unit(a):
    return a / _norm(a)


def _acos(x):
    return ca.acos(x)


def _dsign_on(x, sign):
    """OpenSim ``DSIGN(x) == sign`` with DSIGN(x) = x >= 0 ? 1 : -1."""
    return x >= 0 if sign > 0 else x < 0


def _intersect_lines(p1, p2, p3, p4):
    """WrapMath::IntersectLines: closest points of lines p1p2 and p3p4.

    Returns (pInt1 on line 1, s along p1->p2 as a fraction, pInt2 on line 2, t)."""
    v1 = p2 - p1
    mag1 = _norm(v1)
    vec1 = v1 / mag1
    v2 = p4 - p3
    mag2 = _norm(v2)
    vec2 = v2 / mag2
    cp = _cross(vec1, vec2)
    denom = _dot(cp, cp)
    d = p3 - p1
    t = _dot(d, _cross(vec1, cp)) / denom
    pint2 = p3 + t * vec2
    s = _dot(d, _cross(vec2, cp)) / denom
    pint1 = p1 + s * vec1
    return pint1, s / mag1, pint2, t / mag2


def _select(cond, a, b):
    return ca.if_else(cond, a, b)


# ---------------------------------------------------------------------- cylinder
def _cylinder_kernel(p1, p2, radius, length, axis, sign, single, n_adjust):
    """WrapCylinder::wrapLine on points p1, p2 in the cylinder frame.

    Returns (code, r1, r2, arc length, adjustment-unfinished flag)."""
    R = radius
    r_sq = R * R
    dn = ca.DM([0.0, 0.0, 1.0])
    d1 = p1[0] ** 2 + p1[1] ** 2
    d2 = p2[0] ** 2 + p2[1] ** 2
    inside = ca.logic_or(d1 < r_sq, d2 < r_sq)

    c0 = ca.vertcat(0.0, 0.0, -0.5 * length)
    c1 = ca.vertcat(0.0, 0.0, 0.5 * length)
    near12, t12, near00, _ = _intersect_lines(p1, p2, c0, c1)
    dd = near12 - near00
    hit = ca.logic_and(_dot(dd, dd) < r_sq, ca.logic_and(t12 > 0.0, t12 < 1.0))

    p11 = ca.vertcat(0.0, 0.0, p1[2])
    p22 = ca.vertcat(0.0, 0.0, p2[2])

    def candidates(p, pax):
        vv = p - pax
        pdist = _norm(vv)
        vv = vv / pdist
        sin_t = R / pdist
        dist = R * sin_t
        pp = pax + dist * vv
        dist2 = ca.sqrt(r_sq - dist * dist)
        uu = _cross(dn, vv)
        return pp + dist2 * uu, pp - dist2 * uu, pdist

    r1a, r1b, p11_dist = candidates(p1, p11)
    r2a, r2b, p22_dist = candidates(p2, p22)

    if axis is not None:
        on = lambda x: _dsign_on(x, sign)  # noqa: E731
        side1, side2 = on(p1[axis]), on(p2[axis])
        either = ca.logic_or(side1, side2)
        diff = (p1[axis] >= 0) != (p2[axis] >= 0)
        code = _select(either,
                       _select(hit, _MANDATORY,
                               _select(ca.logic_and(diff, ca.logic_not(on(near12[axis]))),
                                       _WRAPPED, _NOWRAP)),
                       _WRAPPED)
        r1am, r1bm, r2am, r2bm = r1a - p11, r1b - p11, r2a - p22, r2b - p22
        alpha = _acos(_dot(r1am, r2bm) / (_norm(r1am) * _norm(r2bm)))
        beta = _acos(_dot(r1bm, r2am) / (_norm(r1bm) * _norm(r2am)))
        gt = alpha > beta
        a_on, b_on = on(r1a[axis]), on(r1b[axis])
        ra2_on, rb2_on = on(r2a[axis]), on(r2b[axis])
        # choice "A" = (r1a, r2b), "B" = (r1b, r2a): OpenSim's four cases
        none_on = ca.logic_and(ca.logic_not(ca.logic_or(a_on, b_on)),
                               ca.logic_not(ca.logic_or(ra2_on, rb2_on)))
        sel_a = _select(ca.logic_and(a_on, b_on), ca.logic_not(ra2_on),
                        _select(a_on, 1,
                                _select(b_on, 0,
                                        _select(ra2_on, 0, _select(rb2_on, 1, gt)))))
        far = ca.logic_or(none_on, _select(sel_a, gt, ca.logic_not(gt)))
        r1 = _select(sel_a, r1a, r1b)
        r2 = _select(sel_a, r2b, r2a)
        sum_musc = (r1 - p1) + (r2 - p2)
        sum_r = (r1 - p11) + (r2 - p22)
        long_wrap = _dot(sum_r, sum_musc) < 0.0
    else:
        code = _select(hit, _MANDATORY, _NOWRAP)
        u1a, u1b = _unit(r1a - p11), _unit(r1b - p11)
        u2a, u2b = _unit(r2a - p22), _unit(r2b - p22)
        j1, j2, j3, j4 = _dot(u1a, u2a), _dot(u1a, u2b), _dot(u1b, u2a), _dot(u1b, u2b)
        c1_ = ca.logic_and(j1 > j2, ca.logic_and(j1 > j3, j1 > j4))
        c2_ = ca.logic_and(j2 > j3, j2 > j4)
        c3_ = j3 > j4
        r1 = _select(c1_, r1a, _select(c2_, r1a, _select(c3_, r1b, r1b)))
        r2 = _select(c1_, r2a, _select(c2_, r2b, _select(c3_, r2a, r2b)))
        far = 0
        long_wrap = 0

    # apex of the wrap, from the point on the muscle line split in the ratio of the
    # distances of p1 and p2 to the axis
    tt = p11_dist / (p11_dist + p22_dist)
    mpt = p1 + tt * (p2 - p1)
    axispt = ca.vertcat(0.0, 0.0, mpt[2])
    l1 = _unit(p1 - axispt)
    l2 = _unit(p2 - axispt)
    pn = _unit(_cross(l1, l2))
    vert1 = _unit(_cross(dn, pn))
    vert2 = _unit(_cross(pn, dn))
    apex1 = axispt + R * vert1
    apex2 = axispt + R * vert2
    e1, e2 = mpt - apex1, mpt - apex2
    closer1 = _dot(e1, e1) < _dot(e2, e2)
    apex = _select(far, _select(closer1, apex2, apex1), _select(closer1, apex1, apex2))

    # slide r1/r2 along the cylinder to the plane through p1, p2 and the apex
    uu = _unit(p1 - apex)
    vv = _unit(p2 - apex)
    pn2 = _unit(_cross(uu, vv))
    dpl = -_dot(p1, pn2)

    def slide(r, p_self, p_other):
        ra = r - 10.0 * dn
        vec = 20.0 * dn
        dotp = _dot(vec, pn2)
        tpl = (-dpl - _dot(pn2, ra)) / dotp
        ok = ca.logic_and(ca.fabs(dotp) >= _LINE_EPSILON,
                          ca.logic_and(tpl >= -_LINE_EPSILON, tpl <= 1.0 + _LINE_EPSILON))
        rp = ra + tpl * vec
        # OpenSim projects rp on the line through p11 with *direction* p22 (for both
        # tangent points): the cylinder axis, or p11 itself when p22 is the origin
        pon = _select(p22[2] == 0, p11, ca.vertcat(0.0, 0.0, rp[2]))
        e_a = pon - p_other
        e_b = p_self - p_other
        return _select(ca.logic_and(ok, _dot(e_a, e_a) < _dot(e_b, e_b)), rp, r)

    r1n = slide(r1, p11, p22)
    r2n = slide(r2, p22, p11)
    half = 0.5 * length
    out1 = ca.logic_or(r1n[2] < -half, r1n[2] > half)
    out2 = ca.logic_or(r2n[2] < -half, r2n[2] > half)
    beyond = ca.logic_and(out1, out2)

    sense = _select(long_wrap, -1.0, 1.0)
    r1f, r2f, unfinished = r1n, r2n, ca.DM(0)
    if not single:
        done = ca.DM(0)
        for _ in range(n_adjust):
            L, axial, theta = _spiral(r1f, r2f, R, long_wrap)
            nseg = ca.fmax(1.0, ca.floor(L / _CYL_SEGMENT))
            can = ca.logic_and(nseg >= 2, ca.logic_not(done))
            ts = 1.0 / nseg
            w1 = _spiral_point(r1f, axial, sense, ts, theta)
            need1, r1adj = _adjust_tangent(p1, r1f, w1)
            a1 = ca.logic_and(can, need1)
            r1f = _select(a1, r1adj, r1f)
            # OpenSim's CalcSpiralWrapPoint captures r1 by reference: the point used
            # for r2 is built from the r1 just adjusted (same theta and axial distance)
            w2 = _spiral_point(r1f, axial, sense, 1.0 - ts, theta)
            need2, r2adj = _adjust_tangent(p2, r2f, w2)
            a2 = ca.logic_and(can, need2)
            r2f = _select(a2, r2adj, r2f)
            done = ca.logic_or(done, ca.logic_not(ca.logic_or(a1, a2)))
        unfinished = ca.logic_not(done)
    L = _spiral(r1f, r2f, R, long_wrap)[0]
    code = _select(inside, _INSIDE, _select(code == _NOWRAP, _NOWRAP,
                                            _select(beyond, _NOWRAP, code)))
    return code, r1f, r2f, L, unfinished


def _closest_on_line(pt, line_pt, line):
    """WrapMath::GetClosestPointOnLineToPoint (``line`` is a direction)."""
    v2 = line / _norm(line)
    return line_pt + _dot(pt - line_pt, v2) * v2


def _spiral(r1, r2, R, long_wrap):
    """Helix from r1 to r2 on the cylinder (WrapCylinder::_make_spiral_path of OpenSim
    4.6): (length, signed axial distance, swept signed angle about +z).

    OpenSim 4.6 measures the angle with atan2 about +z and takes ``2 pi - theta`` for a
    long (far-side) wrap, so a far-side wrap whose short way is clockwise sweeps
    ``2 pi + |theta|``; reproduced as is."""
    axial = r2[2] - r1[2]
    uu = ca.vertcat(r1[0], r1[1], 0.0)
    vv = ca.vertcat(r2[0], r2[1], 0.0)
    theta = ca.atan2(uu[0] * vv[1] - uu[1] * vv[0], _dot(uu, vv))
    theta = _select(long_wrap, 2.0 * math.pi - theta, theta)
    L = ca.sqrt((R * theta) ** 2 + axial ** 2)
    return L, axial, theta


def _spiral_point(r1, axial, sense, t, theta):
    """Point at fraction t of the helix: r1 rotated about +z by sense t theta, moved
    t axial along z."""
    ang = sense * t * theta
    c, s = ca.cos(ang), ca.sin(ang)
    return ca.vertcat(c * r1[0] - s * r1[1], s * r1[0] + c * r1[1], r1[2] + t * axial)


def _adjust_tangent(pt, r, w):
    """WrapCylinder::_adjust_tangent_point: (needs adjusting, adjusted point)."""
    pr = _unit(r - pt)
    rw = _unit(w - r)
    alpha = _acos(pr[2])
    omega = _acos(rw[2])
    need = ca.fabs(alpha - omega) > _CYL_TANGENCY
    dn = ca.DM([0.0, 0.0, 1.0])
    p1a = r + (pt - r)[2] * dn
    w1a = r + (w - r)[2] * dn
    _, _, pint, _ = _intersect_lines(pt, w, p1a, w1a)
    return need, r + 1.5 * (pint - r)


# ---------------------------------------------------------------------- sphere
def _sphere_kernel(p1, p2, radius, axis, sign):
    """WrapSphere::wrapLine on p1, p2 in the sphere frame: (code, r1, r2, arc length)."""
    R = float(radius)
    inside = ca.logic_or(_norm(p1) < R, _norm(p2) < R)
    ri = p1 - p2
    mp = -p2
    a = _dot(ri, ri)
    b = -2.0 * _dot(mp, ri)
    c = _dot(mp, mp) - R * R
    disc = b * b - 4.0 * a * c
    sq = ca.sqrt(ca.fmax(disc, 0.0))
    l1 = (-b + sq) / (2.0 * a)
    l2 = (-b - sq) / (2.0 * a)
    nohit = ca.logic_or(disc < 0.0, ca.logic_or(
        ca.logic_not(ca.logic_and(l1 > 0.0, l1 < 1.0)),
        ca.logic_or(ca.logic_not(ca.logic_and(l2 > 0.0, l2 < 1.0)), l1 < l2)))
    p1p2 = _unit(p1 - p2)
    np2 = _unit(p2)
    n = _unit(_cross(p1p2, np2))

    def tangents(p):
        y = _unit(-p)
        z = _cross(n, y)
        pm = _norm(p)
        a1 = ca.asin(R / pm)
        ca1, sa1 = ca.cos(a1), ca.sin(a1)
        return (p + (ca1 * y - sa1 * z) * pm * ca1, p + (ca1 * y + sa1 * z) * pm * ca1)

    r1a, r1b = tangents(p1)
    r2a, r2b = tangents(p2)
    u1a, u1b, u2a, u2b = _unit(r1a), _unit(r1b), _unit(r2a), _unit(r2b)
    j1, j2, j3, j4 = _dot(u1a, u2a), _dot(u1a, u2b), _dot(u1b, u2a), _dot(u1b, u2b)
    c1_ = ca.logic_and(j1 > j2, ca.logic_and(j1 > j3, j1 > j4))
    c2_ = ca.logic_and(j2 > j3, j2 > j4)
    c3_ = j3 > j4
    r1 = _select(c1_, r1a, _select(c2_, r1a, _select(c3_, r1b, r1b)))
    r2 = _select(c1_, r2a, _select(c2_, r2b, _select(c3_, r2a, r2b)))
    code = ca.DM(_WRAPPED)
    far = ca.DM(0)
    if axis is not None:
        on = lambda x: _dsign_on(x, sign)  # noqa: E731
        side1, side2 = on(p1[axis]), on(p2[axis])
        either = ca.logic_or(side1, side2)
        tpar = _dot(-p1, p1p2)
        mm = p1 + tpar * p1p2
        tt = -tpar  # OpenSim compares this distance (m) with the interval (0, 1)
        hit = ca.logic_and(_dot(mm, mm) < R * R, ca.logic_and(tt > 0.0, tt < 1.0))
        diff = (p1[axis] >= 0) != (p2[axis] >= 0)
        code = _select(either, _select(hit, _MANDATORY, _select(
            ca.logic_and(diff, ca.logic_not(on(mm[axis]))), _WRAPPED, _NOWRAP)),
            _WRAPPED)
        notboth = ca.logic_or(ca.logic_not(side1), ca.logic_not(side2))
        wax = ca.DM.zeros(3)
        wax[axis] = float(sign)
        sm = _unit(-p1 - p2)
        q1 = _dot(u1a, sm) > _dot(u1b, sm)
        cr1, cr11 = _select(q1, r1a, r1b), _select(q1, r1b, r1a)
        q2 = _dot(u2a, sm) > _dot(u2b, sm)
        cr2, cr22 = _select(q2, r2a, r2b), _select(q2, r2b, r2a)
        sm2 = _unit((cr1 - p1) + (cr2 - p2))
        flip = _dot(sm2, wax) < 0.0
        cr1, cr2 = _select(flip, cr11, cr1), _select(flip, cr22, cr2)
        sm3 = (cr1 - p1) + (cr2 - p2)
        cfar = _dot(cr1 + cr2, sm3) < 0.0
        r1 = _select(notboth, cr1, r1)
        r2 = _select(notboth, cr2, r2)
        far = ca.logic_and(notboth, cfar)
    angle = _acos(_dot(_unit(r1), _unit(r2)))
    angle = _select(far, -(2.0 * math.pi - angle), angle)
    L = R * angle
    code = _select(inside, _INSIDE, _select(nohit, _NOWRAP, code))
    return code, r1, r2, L


# ---------------------------------------------------------------------- ellipsoid
_ELL_TINY = 0.00000001
_MU_BLEND_MIN = 0.7073
_MU_BLEND_MAX = 0.9
_NUM_FAN_SAMPLES = 300
_SV_BOUNDARY_BLEND = 0.3


def _eq0(x: float) -> bool:
    return abs(x) <= _ROUNDOFF


def _closest_point_to_ellipse(a, b, u, v):
    """WrapEllipsoid::closestPointToEllipse (Graphics Gems IV, Eberly): (x, y)."""
    a2, b2 = a * a, b * b
    a2u2, b2v2 = a2 * u * u, b2 * v * v
    near_x, near_y = _eq0(u), _eq0(v)
    if near_x and near_y:
        if a < b:
            return (-a if u < 0.0 else a), v
        return u, (-b if v < 0.0 else b)
    if near_x:
        if a >= b or abs(v) >= b - a2 / b:
            return u, (b if v >= 0 else -b)
        y = b2 * v / (b2 - a2)
        ydb = y / b
        return a * math.sqrt(abs(1 - ydb * ydb)), y
    if near_y:
        if b >= a or abs(u) >= a - b2 / a:
            return (a if u >= 0 else -a), v
        x = a2 * u / (a2 - b2)
        xda = x / a
        return x, b * math.sqrt(abs(1 - xda * xda))
    if (u / a) ** 2 + (v / b) ** 2 < 1.0:
        t = 0.0
    else:
        t = max(a, b) * math.sqrt(u * u + v * v)
    P = Q = 0.0
    for _ in range(64):
        P = t + a2
        P2 = P * P
        Q = t + b2
        Q2 = Q * Q
        f = P2 * Q2 - a2u2 * Q2 - b2v2 * P2
        if abs(f) < 1e-09:
            break
        fp = 2.0 * (P * Q * (P + Q) - a2u2 * Q - b2v2 * P)
        t -= f / fp
    return a2 * u / P, b2 * v / Q


def _find_closest_point(a, b, c, u, v, w, dims, special=-1):
    """WrapEllipsoid::findClosestPoint: closest point on (x/a)²+(y/b)²+(z/c)²=1 to
    (u, v, w); ``dims`` are the unnormalised dimensions OpenSim uses to pick the
    special-case plane. Returns (x, y, z) or None (OpenSim returns -1, leaves x,y,z)."""
    if special < 0:
        best = math.inf
        uvw = (u, v, w)
        for i in range(3):
            if _eq0(uvw[i]):
                s = sum(dims[j] for j in range(3) if j != i)
                if best > s:
                    special, best = i, s
    if special == 0:
        y, z = _closest_point_to_ellipse(b, c, v, w)
        return np.array([u, y, z])
    if special == 1:
        z, x = _closest_point_to_ellipse(c, a, w, u)
        return np.array([x, v, z])
    if special == 2:
        x, y = _closest_point_to_ellipse(a, b, u, v)
        return np.array([x, y, w])
    a2, b2, c2 = a * a, b * b, c * c
    a2u2, b2v2, c2w2 = a2 * u * u, b2 * v * v, c2 * w * w
    if (u / a) ** 2 + (v / b) ** 2 + (w / c) ** 2 < 1.0:
        t = 0.0
    else:
        t = max(a, b, c) * math.sqrt(u * u + v * v + w * w)
    for _ in range(64):
        P, Q, R = t + a2, t + b2, t + c2
        P2, Q2, R2 = P * P, Q * Q, R * R
        f = P2 * Q2 * R2 - a2u2 * Q2 * R2 - b2v2 * P2 * R2 - c2w2 * P2 * Q2
        if abs(f) < 1e-09:
            return np.array([a2 * u / P, b2 * v / Q, c2 * w / R])
        PQ, PR, QR, PQR = P * Q, P * R, Q * R, P * Q * R
        fp = 2.0 * (PQR * (QR + PR + PQ) - a2u2 * QR * (Q + R) - b2v2 * PR * (P + R)
                    - c2w2 * PQ * (P + Q))
        t -= f / fp
    return None


def _keep(new, old):
    return old if new is None else new


def _nrm(v):
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v * 0.0


def _ell_tangent_point(p1e, r1, p1, m, a, vs, vs4):
    """WrapEllipsoid::calcTangentPoint (Levenberg-Marquardt, in normalised units)."""
    r1 = r1.copy()
    if abs(p1e) < 0.0001:
        return p1.copy()

    def residual(r1, d1):
        nr1 = 2.0 * (r1 - m) / (a * a)
        return np.array([vs @ r1 + vs4, np.sum(((r1 - m) / a) ** 2) - 1.0,
                         nr1 @ r1 + d1, nr1 @ p1 + d1])

    nr1 = 2.0 * (r1 - m) / (a * a)
    d1 = -(nr1 @ r1)
    ee = residual(r1, d1)
    ssqo = ssq = float(ee @ ee)
    alpha = 0.01
    nit = 0
    while ssq > _ELL_TINY and nit < 50:
        nit += 1
        dedth = np.zeros((4, 4))
        dedth[:3, 0] = vs
        dedth[:3, 1] = 2.0 * (r1 - m) / (a * a)
        dedth[:3, 2] = 2.0 * (2.0 * r1 - m) / (a * a)
        dedth[:3, 3] = 2.0 * p1 / (a * a)
        dedth[3] = [0.0, 0.0, 1.0, 1.0]
        pcos = _nrm(p1 - r1) @ _nrm(p1 - m)
        dd = 1.0 - pcos ** 100 if pcos > 0.1 else 1.0
        v = -(dedth @ ee)
        dedth2 = dedth @ dedth.T
        diag = np.diag(dedth2).copy()
        nit2 = 0
        vt = np.zeros(4)
        while ssq >= ssqo and nit2 < 1000:
            for i in range(4):
                dedth2[i, i] = diag[i] * (1.0 + alpha)
            vt = dd * (np.linalg.inv(dedth2) @ v) / 16.0
            r1 = r1 + vt[:3]
            d1 += vt[3]
            ee = residual(r1, d1)
            ssqo = ssq
            ssq = float(ee @ ee)
            alpha *= 4.0
            nit2 += 1
        alpha /= 8.0
        fakt = 0.5
        nit2 = 0
        while ssq <= ssqo and nit2 < 1000:
            fakt *= 2.0
            r1 = r1 + vt[:3] * fakt
            d1 += vt[3] * fakt
            ee = residual(r1, d1)
            ssqo = ssq
            ssq = float(ee @ ee)
            nit2 += 1
        r1 = r1 - vt[:3] * fakt
        d1 -= vt[3] * fakt
        ee = residual(r1, d1)
        ssq = float(ee @ ee)
        ssqo = ssq
    return r1


def _ell_distance(r1, r2, m, a, vs, vs4, far, factor):
    """WrapEllipsoid::CalcDistanceOnEllipsoid: (polygon length, number of points)."""
    dr = r1 - r2
    ln = float(np.linalg.norm(dr)) / factor
    if ln < 0.001:
        return ln * factor, 2
    nseg = int(ln / 0.001)
    if nseg <= 0:
        return ln, 0
    nseg = min(nseg, 499)
    imax = int(np.argmax(np.abs(vs)))  # first maximum, as OpenSim's strict '>'
    u = np.zeros(3)
    u[imax] = 1.0
    mu = (-(vs @ m) - vs4) / (vs @ u)
    a0 = m + mu * u
    ar1 = _nrm(r1 - a0)
    ar2 = _nrm(r2 - a0)
    phi0 = math.acos(float(ar1 @ ar2))
    dphi = -(2 * math.pi - phi0) / nseg if far else phi0 / nseg
    vsz = _nrm(np.cross(ar1, ar2))
    vsy = np.cross(vsz, ar1)
    pts = [r1]
    f2 = (a0 - m) / a
    cc = f2 @ f2 - 1.0
    for i in range(nseg - 1):
        phi = (i + 1) * dphi
        r = ar1 * math.cos(phi) + vsy * math.sin(phi)
        f1 = r / a
        aa = f1 @ f1
        bb = 2.0 * (f1 @ f2)
        mu3 = (-bb + math.sqrt(bb * bb - 4.0 * aa * cc)) / (2.0 * aa)
        pts.append(a0 + mu3 * r)
    pts.append(r2)
    length = sum(float(np.linalg.norm(pts[i + 1] - pts[i])) for i in range(nseg))
    return length, len(pts), pts


def ellipsoid_wrap_numeric(p1, p2, dimensions, quadrant: str = "all",
                           method: str = "hybrid"):
    """OpenSim's WrapEllipsoid::wrapLine in NumPy (points in the ellipsoid frame, m).

    Returns ``(code, r1, r2, arc_length)`` with code 0 no wrap, 1 a point inside,
    3 wrapped (the ellipsoid always reports a mandatory wrap).
    """
    dims = np.asarray(dimensions, dtype=float)
    axis, sign = _QUADRANTS[quadrant.strip().lower()]
    factor = 3.0 / float(np.sum(dims))
    p1 = np.asarray(p1, dtype=float).reshape(3) * factor
    p2 = np.asarray(p2, dtype=float).reshape(3) * factor
    m = np.zeros(3)
    a = dims * factor
    nan3 = np.full(3, np.nan)
    p1e = float(np.sum(((p1 - m) / a) ** 2) - 1.0)
    p2e = float(np.sum(((p2 - m) / a) ** 2) - 1.0)
    if p1e < -0.0001 or p2e < -0.0001:
        return _INSIDE, nan3, nan3, 0.0
    p1p2 = p1 - p2
    ppm = float(_nrm(p1 - m) @ _nrm(p2 - m)) - 1.0
    if abs(ppm) < 0.0001:
        return _NOWRAP, nan3, nan3, 0.0
    f1 = p1p2 / a
    f2 = (p2 - m) / a
    aa, bb, cc = f1 @ f1, 2.0 * (f1 @ f2), f2 @ f2 - 1.0
    disc = bb * bb - 4.0 * aa * cc
    if disc < 0.0:
        return _NOWRAP, nan3, nan3, 0.0
    l1 = (-bb + math.sqrt(disc)) / (2.0 * aa)
    l2 = (-bb - math.sqrt(disc)) / (2.0 * aa)
    if not (0.0 < l1 < 1.0) or not (0.0 < l2 < 1.0):
        return _NOWRAP, nan3, nan3, 0.0
    r1 = p2 + l1 * p1p2
    r2 = p2 + l2 * p1p2
    r1r2 = r2 - r1  # MAKE_3DVECTOR21(r2, r1, r1r2)
    mu = np.abs(_nrm(p1p2))
    with np.errstate(divide="ignore", invalid="ignore"):  # as OpenSim: inf/NaN unused
        t = (m - r1) / r1r2
        t_sv = [r1 + t[i] * r1r2 for i in range(3)]
    t_c1 = [_find_closest_point(*a, *t_sv[i], dims, i) for i in range(3)]
    best = 0
    for i in (1, 2):
        if mu[i] > mu[best]:
            best = i
    c1 = np.full(3, np.nan)
    sv = np.full(3, np.nan)
    fan_weight = -math.inf
    mub = float(mu[best])
    if method in ("hybrid", "axial"):
        if method == "hybrid" and mub > _MU_BLEND_MIN:
            s = 1.0
            tb = t[best]
            if tb < 0.0 or tb > 1.0:
                s = 0.0
            elif tb < _SV_BOUNDARY_BLEND:
                s = tb / _SV_BOUNDARY_BLEND
            elif tb > 1.0 - _SV_BOUNDARY_BLEND:
                s = (1.0 - tb) / _SV_BOUNDARY_BLEND
            if s < 1.0:
                mub = _MU_BLEND_MIN + s * (mub - _MU_BLEND_MIN)
        if method == "axial" or mub > _MU_BLEND_MIN:
            c1 = np.array(t_c1[best], dtype=float)
            sv = t_sv[best].copy()
        if method == "hybrid" and mub < _MU_BLEND_MAX:
            v_sum = np.zeros(3)
            sv_mid = r1 + 0.5 * r1r2
            ci = t_c1[0]
            for i in range(1, _NUM_FAN_SAMPLES - 1):
                tt = i / _NUM_FAN_SAMPLES
                svi = r1 + tt * r1r2
                cn = _find_closest_point(*a, *svi, dims)
                ci = ci if cn is None else cn  # OpenSim keeps the previous values
                v_sum += _nrm(ci - svi)
            v_sum = _nrm(v_sum)
            tc = sv_mid + v_sum
            if mub <= _MU_BLEND_MIN:
                c1 = _keep(_find_closest_point(*a, *tc, dims), c1)
                sv = sv_mid
                fan_weight = 1.0
            else:
                tt = (mub - _MU_BLEND_MIN) / (_MU_BLEND_MAX - _MU_BLEND_MIN)
                c1b = _keep(_find_closest_point(*a, *tc, dims), ci)
                c1m = tt * c1 + (1.0 - tt) * c1b
                sv = tt * sv + (1.0 - tt) * sv_mid
                c1 = _keep(_find_closest_point(*a, *c1m, dims), c1)
                fan_weight = 1.0 - tt
    else:
        sv = r1 + 0.5 * (r2 - r1)
        c1 = _keep(_find_closest_point(*a, *sv, dims), c1)
    use_c1 = True
    if method == "axial":
        use_c1 = bool(0.0 < t[best] < 1.0)
    if use_c1:
        r1 = c1.copy()
        r2 = c1.copy()
    if axis is not None:
        dist = c1[axis] - m[axis]
        if (1 if dist >= 0.0 else -1) != sign:
            orig = c1.copy()
            c1 = c1.copy()
            c1[axis] = -c1[axis]
            r1 = c1.copy()
            r2 = c1.copy()
            # OpenSim's EQUAL_WITHIN_ERROR(fanWeight, -Infinity) is never true (inf - inf
            # is NaN), so fanWeight stays -inf when the fan was not used
            if abs(fan_weight - (-math.inf)) <= _ROUNDOFF:  # pragma: no cover
                fan_weight = 1.0 - (mub - _MU_BLEND_MIN) / (_MU_BLEND_MAX - _MU_BLEND_MIN)
            fan_weight = min(fan_weight, 1.0)
            if fan_weight > 0.0:
                bis = (orig[axis] + c1[axis]) / 2.0
                c1[axis] = c1[axis] + fan_weight * (bis - c1[axis])
                c1 = _keep(_find_closest_point(*a, *c1, dims), c1)
    vs = _nrm(np.cross(p1p2, p1 - c1))
    vs4 = -(vs @ c1)
    r1 = _ell_tangent_point(p1e, r1, p1, m, a, vs, vs4)
    r2 = _ell_tangent_point(p2e, r2, p2, m, a, vs, vs4)
    far = False
    while True:
        res = _ell_distance(r1, r2, m, a, vs, vs4, far, factor)
        length, npts = res[0], res[1]
        if axis is not None and npts > 2 and not far:
            pts = res[2]
            w1, w2 = pts[1], pts[-2]
            if (_nrm(p1 - r1) @ _nrm(w1 - r1) > 0.0
                    or _nrm(p2 - r2) @ _nrm(w2 - r2) > 0.0):
                far = True
                continue
        break
    return _MANDATORY, r1 / factor, r2 / factor, length / factor


class _EllipsoidCallback(ca.Callback):
    """casadi wrapper of :func:`ellipsoid_wrap_numeric` (p1, p2) -> (code, r1, r2, L);
    derivatives by casadi's finite differences (MX graphs only)."""

    def __init__(self, name, obj: WrapEllipsoid, method: str):
        ca.Callback.__init__(self)
        self._obj = obj
        self._method = method
        self.construct(name, {"enable_fd": True, "fd_method": "central"})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 4

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(3, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(3, 1) if i in (1, 2) else ca.Sparsity.dense(1, 1)

    def eval(self, args):
        code, r1, r2, L = ellipsoid_wrap_numeric(np.array(args[0]).ravel(),
                                                 np.array(args[1]).ravel(),
                                                 self._obj.dimensions,
                                                 self._obj.quadrant, self._method)
        return [ca.DM(code), ca.DM(r1), ca.DM(r2), ca.DM(L)]


# ============================================================================ assembly
_CALLBACKS: list = []


def _is_sx(x) -> bool:
    return isinstance(x, ca.SX)


def _forward_adjoint(name, ins, outs, in_names, out_names) -> ca.Function:
    """casadi's ``adj1_<name>`` of the SX function ``name(ins) -> outs``: the adjoint
    ``J^T v`` with ``J`` (outputs x 6) from forward-mode AD over the 6 input entries,
    an output whose adjoint is 0 contributing 0.

    The kernels' discarded branches (a segment that does not touch the cylinder, a
    tangent search that does not apply) and their unused outputs (the tangent points
    of a segment that does not wrap) hold NaN partial derivatives; forward mode masks
    them (``if_else`` drops the NaN tangent), reverse mode multiplies them by a zero
    adjoint (0 * NaN = NaN). A path length's reverse-mode gradient costs one sweep
    instead of one forward sweep per coordinate the path depends on (~13 for a
    gastrocnemius), so its kernels get this NaN-free adjoint: the same derivative
    wherever forward mode gives one (tests/test_paths.py).
    """
    x = ca.vertcat(*ins)
    y = ca.vertcat(*outs)
    J = ca.jtimes(y, x, ca.SX.eye(x.numel()))          # forward mode, one seed per entry
    nom = [ca.SX.sym(f"out_{n}", o.sparsity()) for n, o in zip(out_names, outs)]
    seeds = [ca.SX.sym(f"adj_{n}", o.sparsity()) for n, o in zip(out_names, outs)]
    v = ca.vertcat(*[ca.vec(v) for v in seeds])
    # an output with a zero adjoint (unused downstream) contributes 0 even where its
    # partials are NaN: the masking forward mode does with if_else
    g = ca.vertcat(*[sum((ca.if_else(v[j] == 0, 0, J[j, i] * v[j])
                          for j in range(y.numel())), ca.SX(0))
                     for i in range(x.numel())])
    sens, k = [], 0
    for i in ins:
        sens.append(ca.reshape(g[k:k + i.numel()], i.size1(), i.size2()))
        k += i.numel()
    return ca.Function(f"adj1_{name}", list(ins) + nom + seeds, sens,
                       list(in_names) + [f"out_{n}" for n in out_names]
                       + [f"adj_{n}" for n in out_names],
                       [f"adj_{n}" for n in in_names], {"never_inline": True})


#: The cylinder kernels with radius and length as inputs, one per (axis, sign, single,
#: n_adjust): building the unrolled adjustment in Python costs ~0.4 s per kernel, and a
#: model's cylinders share a few of these shapes (the swimmer: 42 kernels, 16 of them
#: unrolled). Evaluated on a cylinder's constants, the graph folds back to the
#: cylinder's own kernel (casadi folds operations on constants as it builds them).
_GENERIC_CYLINDERS: dict = {}


def _generic_cylinder_kernel(axis, sign, single: bool, n_adjust: int) -> ca.Function:
    """(p1, p2, radius, length) -> (code, r1, r2, L, unfinished), :func:`_cylinder_kernel`
    with the cylinder's dimensions as inputs."""
    key = (axis, sign, bool(single), int(n_adjust))
    if key not in _GENERIC_CYLINDERS:
        a, b = ca.SX.sym("p1", 3), ca.SX.sym("p2", 3)
        R, length = ca.SX.sym("radius"), ca.SX.sym("length")
        outs = _cylinder_kernel(a, b, R, length, axis, sign, single, n_adjust)
        _GENERIC_CYLINDERS[key] = ca.Function(
            "wrap_cylinder_kernel", [a, b, R, length], list(outs),
            ["p1", "p2", "radius", "length"], ["code", "r1", "r2", "arc_length", "unfinished"])
    return _GENERIC_CYLINDERS[key]


def _kernel(obj: WrapObject, wrap: PathWrap, single: bool, n_adjust: int, cache: dict):
    """Named casadi Function (p1, p2 in the wrap frame) -> (code, r1, r2, L, unfinished)."""
    key = (id(obj), wrap.method, single, n_adjust)
    if key in cache:
        return cache[key][1]
    lifecycle.check()     # building one kernel takes up to ~0.4 s (the adjustment)
    axis, sign = obj.wrap_axis
    name = f"wrap_{obj.tag}_{obj.name}".replace("-", "_")
    if isinstance(obj, WrapEllipsoid):
        cb = _EllipsoidCallback(name + "_cb", obj, wrap.method)
        a = ca.MX.sym("p1", 3)
        b = ca.MX.sym("p2", 3)
        code, r1, r2, L = cb(a, b)
        f = ca.Function(name, [a, b], [code, r1, r2, L, ca.MX(0)],
                        ["p1", "p2"], ["code", "r1", "r2", "arc_length", "unfinished"])
        _CALLBACKS.append(cb)  # casadi holds callbacks by reference only
        cache[key] = (cb, f)
        return f
    a = ca.SX.sym("p1", 3)
    b = ca.SX.sym("p2", 3)
    if isinstance(obj, WrapCylinder):
        code, r1, r2, L, unf = _generic_cylinder_kernel(axis, sign, single, n_adjust)(
            a, b, float(obj.radius), float(obj.length))
    elif isinstance(obj, WrapSphere):
        code, r1, r2, L = _sphere_kernel(a, b, obj.radius, axis, sign)
        unf = ca.SX(0)
    else:  # pragma: no cover - parse_wrap_object rejects the rest
        raise ModelError(f"wrap object type {obj.tag} is not supported", where=obj.name)
    # The kernels of paths with several wraps hold the unrolled tangent adjustment
    # (~19k instructions at 100 steps) and are called a few hundred times per path:
    # keep them as call nodes in SX graphs instead of inlining them.
    opts = {} if single else {"never_inline": True, "cache": {
        f"adj1_{name}": _forward_adjoint(name, [a, b], [code, r1, r2, L, unf],
                                         ["p1", "p2"],
                                         ["code", "r1", "r2", "arc_length", "unfinished"])}}
    f = ca.Function(name, [a, b], [code, r1, r2, L, unf], ["p1", "p2"],
                    ["code", "r1", "r2", "arc_length", "unfinished"], opts)
    cache[key] = (f, f)
    return f


class _Cfg:
    """One path configuration: static item order, weight (0/1 expression), the wrap
    data of the items (fresh tangent points r1, r2 and arc length, all ground), the
    wrap points' frozen ground locations (see :func:`_wrapped_length`) and the
    per-position wrap result codes of the current pass."""

    __slots__ = ("items", "swapped", "terminated", "w", "data", "cache", "res")

    def __init__(self, items, swapped, terminated, w, data, cache, res):
        self.items, self.swapped, self.terminated = items, swapped, terminated
        self.w, self.data, self.cache, self.res = w, data, cache, res

    @property
    def key(self):
        return (self.items, self.swapped, self.terminated)

    def child(self, items=None, swapped=None, terminated=None, w=None, data=None,
              res=None):
        return _Cfg(self.items if items is None else items,
                    self.swapped if swapped is None else swapped,
                    self.terminated if terminated is None else terminated,
                    self.w if w is None else w, dict(self.data if data is None else data),
                    dict(self.cache), dict(self.res if res is None else res))


def _masked(w, v, smooth: bool):
    """``w v`` where a zero weight also zeroes a NaN/inf v and its derivative (the
    configurations of weight 0 are evaluated on meaningless points)."""
    if smooth:
        return w * ca.if_else(w > 0, v, 0)
    return ca.if_else(w > 0.5, v, 0)


def _merge(cfgs: list, smooth: bool) -> list:
    """Merge configurations with the same static structure (weights are exclusive)."""
    groups: dict = {}
    for c in cfgs:
        groups.setdefault(c.key, []).append(c)
    out = []
    for key, cs in groups.items():
        if len(cs) == 1:
            out.append(cs[0])
            continue
        w = sum((c.w for c in cs[1:]), cs[0].w)
        den = ca.fmax(w, 1e-300) if smooth else 1

        def mix(vals):
            return sum((_masked(c.w, v, smooth) for c, v in zip(cs[1:], vals[1:])),
                       _masked(cs[0].w, vals[0], smooth)) / den
        data = {k: tuple(mix([c.data[k][m] for c in cs]) for m in range(3))
                for k in cs[0].data}
        zero = (0, ca.DM.zeros(3), ca.DM.zeros(3))
        cache = {k: tuple(mix([c.cache.get(k, zero)[m] for c in cs]) for m in range(3))
                 for k in set().union(*[c.cache for c in cs])}
        res = {i: mix([c.res.get(i, 0) for c in cs]) for i in
               set().union(*[c.res for c in cs])}
        out.append(_Cfg(key[0], key[1], key[2], w, data, cache, res))
    return out


def _nodes(cfg: _Cfg, pos: list, frozen: bool = False) -> list:
    """Path points of a configuration: (item, position, wrap index or None). With
    ``frozen``, wrap points are at their frozen ground locations where frozen."""
    out = []
    for it in cfg.items:
        if it[0] == "p":
            out.append((it, pos[it[1]], None))
            continue
        r1, r2, _ = cfg.data[it[1]]
        if frozen and it[1] in cfg.cache:
            f, g1, g2 = cfg.cache[it[1]]
            r1, r2 = ca.if_else(f, g1, r1), ca.if_else(f, g2, r2)
        out.append((it, r1, it[1]))
        out.append((it, r2, it[1]))
    return out


def _freeze(cfg: _Cfg) -> None:
    """Freeze the ground locations of the wrap points now in the path (first read)."""
    for it in cfg.items:
        if it[0] != "w":
            continue
        r1, r2, _ = cfg.data[it[1]]
        if it[1] in cfg.cache:
            f, g1, g2 = cfg.cache[it[1]]
            cfg.cache[it[1]] = (1, ca.if_else(f, g1, r1), ca.if_else(f, g2, r2))
        else:
            cfg.cache[it[1]] = (1, r1, r2)


def _cfg_length(cfg: _Cfg, pos: list):
    nodes = _nodes(cfg, pos, frozen=True)
    L = 0
    for (_, a, wa), (_, b, wb) in zip(nodes[:-1], nodes[1:]):
        if wa is not None and wa == wb:
            L = L + cfg.data[wa][2]
        else:
            L = L + _norm(b - a)
    return L


def _conditional_weight(p: ConditionalPathPoint, qv, smooth: bool, width: float):
    lo = p.range[0] - CONDITIONAL_TOLERANCE
    hi = p.range[1] + CONDITIONAL_TOLERANCE
    if smooth:
        return 0.25 * (1 + ca.tanh((qv - lo) / width)) * (1 + ca.tanh((hi - qv) / width))
    return ca.if_else(ca.logic_and(qv >= lo, qv <= hi), 1, 0)


def _point_positions(path: GeometryPath, frames, qof, ranges):
    pos = []
    for p in path.points:
        if p.frame not in frames:
            raise ModelError(f"path point {p.name} is fixed in frame {p.frame!r}, which is "
                             "not a body of the model", where=path.name,
                             expected="one of " + ", ".join(frames))
        R, o = frames[p.frame]
        if isinstance(p, MovingPathPoint):
            comps = []
            for f, c, fixed in zip((p.x_location, p.y_location, p.z_location),
                                   (p.x_coordinate, p.y_coordinate, p.z_coordinate),
                                   p.location):
                if f is None:
                    comps.append(fixed)
                    continue
                if c:
                    x = qof(c)
                    if ranges is not None and c in ranges:
                        lo, hi = ranges[c]
                        x = ca.fmin(ca.fmax(x, float(lo)), float(hi))
                else:
                    x = 0.0  # OpenSim evaluates the function at 0
                comps.append(f(x))
            loc = ca.vertcat(*comps)
        else:
            loc = ca.DM(p.location)
        pos.append(ca.mtimes(R, loc) + o)
    return pos


def path_length(path: GeometryPath, frames: Mapping[str, tuple], q: Expr,
                coordinate_names: Sequence[str], smooth: bool = False, *,
                coordinate_ranges: Mapping[str, tuple[float, float]] | None = None,
                smooth_width: float = SMOOTH_WIDTH, tangent_iterations: int = 100,
                wrap_iterations: int = 8, _cache: dict | None = None,
                _diagnostics: dict | None = None):
    """Length of a geometry path as a casadi expression.

    Parameters
    ----------
    path : GeometryPath
    frames : dict
        ``{body: (R (3x3) body -> ground, p (3x1) origin in ground)}`` for q, as returned
        by ``swimopt.physics.multibody.frame_transforms`` ("ground" included).
    q : (n, 1) SX or MX
        The coordinates named by ``coordinate_names`` (full coordinate vector; the
        conditional and moving points look their coordinates up by name).
    coordinate_names : sequence of str
    smooth : bool
        Use the smooth ConditionalPathPoint of width ``smooth_width`` (module docstring);
        everything else stays exact.
    coordinate_ranges : dict, optional
        ``{name: (min, max)}``; MovingPathPoint coordinates are clamped to these ranges
        as OpenSim does (without them, no clamping).
    tangent_iterations : int
        Unrolled cylinder tangent-adjustment steps for paths with two or more wraps
        (OpenSim: until converged, at most 100).
    wrap_iterations : int
        Passes over the wraps of a path with two or more wraps (OpenSim: 8, stopping
        when the length changes by less than 0.5 mm).

    Returns
    -------
    SX or MX scalar, m.
    """
    names = list(coordinate_names)
    index = {n: i for i, n in enumerate(names)}

    def qof(name):
        if name not in index:
            raise ModelError(f"path {path.name} depends on coordinate {name!r}, which is "
                             "not among the coordinates", where=path.name,
                             expected="one of " + ", ".join(names))
        return q[index[name]]

    pos = _point_positions(path, frames, qof, coordinate_ranges)
    act = []
    for p in path.points:
        if isinstance(p, ConditionalPathPoint):
            act.append(_conditional_weight(p, qof(p.coordinate), smooth, smooth_width))
        else:
            act.append(None)  # always active
    n = len(pos)
    if not path.wraps:
        L = 0
        for i in range(n):
            for j in range(i + 1, n):
                mid = act[i + 1:j]
                if any(a is None for a in mid):
                    break
                w = 1
                for a in [act[i], act[j]] + [1 - a for a in mid]:
                    if a is not None:
                        w = w * a
                L = L + w * _norm(pos[j] - pos[i])
        return L
    if (len(path.wraps) > 1 and not isinstance(q, ca.SX)
            and any(isinstance(path.wrap_objects[w.wrap_object], WrapEllipsoid)
                    for w in path.wraps)):
        # Several wraps with an ellipsoid: the configurations' graph (tens of kernels
        # per pass, eight passes, all evaluated at every state, the ellipsoid's
        # finite differences on top) takes minutes; evaluate the state's own
        # configuration numerically instead (_NumericPath).
        return _numeric_path_length(path, frames, pos, act, smooth, tangent_iterations,
                                    wrap_iterations)
    return _wrapped_length(path, frames, pos, act, q, smooth, tangent_iterations,
                           wrap_iterations, {} if _cache is None else _cache,
                           _diagnostics)


def _wrapped_length(path, frames, pos, act, q, smooth, n_adjust, n_outer, cache, diag,
                    prune: bool = False):
    """GeometryPath::applyWrapObjects + calcPathLength over path configurations.

    A configuration holds the static order of its items (path points and wraps) and a
    0/1 weight; applying a wrap to it gives one child per candidate segment (the wrap
    inserted before the segment's second point, weight "this segment was chosen") and
    one for "no wrap"; children with the same order merge (exclusive weights, so the
    weighted sums of their data are exact). Per pass: every wrap in OpenSim's order
    (swapped after the first pass when OpenSim swaps the first two), then the frozen
    wrap-point locations are taken (``_freeze``: OpenSim's cached
    getLocationInGround), then the length. The result is the length of the first pass
    whose length changed by less than 0.5 mm (OpenSim's break), else of the last.

    With ``prune`` (numeric values, :class:`_NumericPath`) configurations of weight 0
    are dropped after each step, so only the state's own configuration is computed.
    """
    n = len(pos)
    cond = [i for i, a in enumerate(act) if a is not None]
    if len(cond) > 8:
        raise ModelError(f"path {path.name} has {len(cond)} ConditionalPathPoints and "
                         "wrap objects", where=path.name, expected="at most 8")
    nw = len(path.wraps)
    single = nw == 1
    for w in path.wraps:
        obj = path.wrap_objects[w.wrap_object]
        if isinstance(obj, WrapEllipsoid) and _is_sx(q):
            raise ModelError(f"path {path.name} wraps over WrapEllipsoid {obj.name}, which "
                             "is evaluated by a numeric callback", where=path.name,
                             expected="MX symbols for q",
                             hint="build this path's length with casadi.MX")
        if obj.body not in frames:
            raise ModelError(f"wrap object {obj.name} is fixed in {obj.body!r}, which is "
                             "not a body of the model", where=path.name)
    cfgs = []
    for mask in itertools.product((0, 1), repeat=len(cond)):
        on = {i for i in range(n) if act[i] is None}
        w = 1
        for i, m in zip(cond, mask):
            if m:
                on.add(i)
                w = w * act[i]
            else:
                w = w * (1 - act[i])
        items = tuple(("p", i) for i in range(n) if i in on)
        cfgs.append(_Cfg(items, False, False, w, {}, {}, {}))
    unfinished = []

    def wrap_segment(k, A, B):
        wrap = path.wraps[k]
        obj = path.wrap_objects[wrap.wrap_object]
        RB, oB = frames[obj.body]
        RW = ca.DM(obj.rotation())
        tW = ca.DM(obj.translation)
        to_w = lambda x: ca.mtimes(RW.T, ca.mtimes(RB.T, x - oB) - tW)  # noqa: E731
        back = lambda x: ca.mtimes(RB, ca.mtimes(RW, x) + tW) + oB  # noqa: E731
        f = _kernel(obj, wrap, single, n_adjust, cache)
        code, r1, r2, L, unf = f(to_w(A), to_w(B))
        unfinished.append(unf)
        return code, back(r1), back(r2), L

    def apply(cfg, pos_i, k):
        items = tuple(it for it in cfg.items if it != ("w", k))
        data = {j: d for j, d in cfg.data.items() if j != k}
        res = dict(cfg.res)
        res[pos_i] = 0
        wrap = path.wraps[k]
        obj = path.wrap_objects[wrap.wrap_object]
        if not obj.active:
            return [cfg.child(items=items, data=data, res=res)]
        r0, r1_ = wrap.range
        ws = 0 if r0 < 1 else r0 - 1
        we = n - 1 if r1_ < 1 else min(r1_ - 1, n - 1)
        on = [it[1] for it in items if it[0] == "p"]
        fwd = [i for i in on if ws <= i <= we]
        if not fwd:
            return [cfg.child(items=items, terminated=True, data=data, res=res)]
        jfwd, jrev = min(fwd), max(fwd)
        tmp = cfg.child(items=items, data=data, res=res)
        nodes = _nodes(tmp, pos)            # where the wrap algorithm sees the points
        seen = _nodes(tmp, pos, True)       # where the length change sees them
        start = max(i for i, nd in enumerate(nodes) if nd[0] == ("p", jfwd))
        end = max(i for i, nd in enumerate(nodes) if nd[0] == ("p", jrev))
        best, minch, broke, last = ca.DM(-1), ca.DM(ca.inf), ca.DM(0), ca.DM(0)
        cands = []
        for a in range(start, end):
            na, nb = nodes[a], nodes[a + 1]
            if na[2] is not None and na[2] == nb[2]:
                continue
            code, r1, r2, L = wrap_segment(k, na[1], nb[1])
            sa, sb = seen[a][1], seen[a + 1][1]
            change = _norm(r1 - sa) + L + _norm(sb - r2) - _norm(sb - sa)
            live = ca.logic_not(broke)
            is_m = ca.logic_and(live, code == _MANDATORY)
            is_w = ca.logic_and(ca.logic_and(live, code == _WRAPPED), change < minch)
            j = len(cands)
            best = ca.if_else(ca.logic_or(is_m, is_w), j, best)
            minch = ca.if_else(is_w, change, minch)
            last = ca.if_else(live, code, last)
            broke = ca.logic_or(broke, is_m)
            cands.append((nb[0], (r1, r2, L)))
        res[pos_i] = last
        out = [cfg.child(items=items, w=cfg.w * ca.if_else(best == -1, 1, 0), data=data,
                         res=res)]
        for j, (before, d) in enumerate(cands):
            at = items.index(before)
            nd = dict(data)
            nd[k] = d
            out.append(cfg.child(items=items[:at] + (("w", k),) + items[at:],
                                 w=cfg.w * ca.if_else(best == j, 1, 0), data=nd, res=res))
        return out

    n_iter = 1 if nw < 2 else int(n_outer)
    lengths = []
    per_pass = []
    for kk in range(n_iter):
        lifecycle.check()
        for i in range(nw):
            new = []
            for cfg in cfgs:
                if cfg.terminated:
                    new.append(cfg)
                    continue
                order = list(range(nw))
                if cfg.swapped:
                    order[0], order[1] = 1, 0
                new.extend(apply(cfg, i, order[i]))
            cfgs = _prune(_merge(new, smooth), prune)
        L = 0
        for cfg in cfgs:
            _freeze(cfg)
            L = L + _masked(cfg.w, _cfg_length(cfg, pos), smooth)
        lengths.append(L)
        per_pass.append((len(cfgs), len(unfinished)))
        if prune and kk > 0 and float(ca.fabs(L - lengths[-2])) < _WRAP_LENGTH_TOL:
            break                  # numeric values: OpenSim's break (same result below)
        if kk == 0 and nw > 1:
            new = []
            for cfg in cfgs:
                if cfg.terminated:
                    new.append(cfg)
                    continue
                sw = ca.if_else(ca.logic_and(cfg.res.get(0, 0) == _NOWRAP,
                                             cfg.res.get(1, 0) == _INSIDE), 1, 0)
                items = tuple(it for it in cfg.items if it != ("w", 0))
                data = {j: d for j, d in cfg.data.items() if j != 0}
                new.append(cfg.child(items=items, swapped=True, w=cfg.w * sw, data=data))
                new.append(cfg.child(w=cfg.w * (1 - sw)))
            cfgs = _prune(_merge(new, smooth), prune)
    out = lengths[-1]
    for kk in range(len(lengths) - 2, 0, -1):
        done = ca.fabs(lengths[kk] - lengths[kk - 1]) < _WRAP_LENGTH_TOL
        out = ca.if_else(done, lengths[kk], out)
    if diag is not None:
        diag["unfinished"] = sum(unfinished, 0) if unfinished else 0
        diag["configurations"] = len(cfgs)
        diag["cfgs"] = cfgs
        diag["kernel_calls"] = len(unfinished)
        diag["per_pass"] = per_pass
        diag["lengths"] = lengths
    return out


def _prune(cfgs: list, prune: bool) -> list:
    """Drop the configurations of numeric weight 0 (``prune``); keep at least one."""
    if not prune:
        return cfgs
    live = [c for c in cfgs if float(c.w) != 0.0]
    return live or cfgs[:1]


#: Central-difference step of :class:`_NumericPath` derivatives (rad or m): the
#: truncation error (h^2/6 times the third derivative) is < 1e-12 m and the
#: round-off (1e-16 L / h) ~1e-10 m/rad.
NUMERIC_PATH_STEP = 1e-6


class _NumericPath(ca.Callback):
    """Length of one path with several wraps over an ellipsoid, evaluated numerically.

    Inputs: the free symbols of the path's point positions, conditional-point weights
    and wrap-body poses (typically the coordinate vector q); output: the length (m).
    :func:`_wrapped_length` runs on the numeric values with ``prune``: one
    configuration per step and a few kernel calls per pass, where the symbolic graph
    of three wraps holds ~100 configurations and thousands of kernel calls, all
    evaluated at every state. Forward derivatives are central differences of step
    :data:`NUMERIC_PATH_STEP` along the seed, restricted to the inputs the geometry
    depends on; the Jacobian sparsity is that dependency, so moment arms about other
    coordinates are structural zeros.
    """

    def __init__(self, name, path, symbols, geometry, layout, smooth, n_adjust,
                 n_outer):
        ca.Callback.__init__(self)
        self._path = path
        self._symbols = [ca.Sparsity.dense(s.numel(), 1) for s in symbols]
        self._geo = geometry
        self._layout = layout
        self._opts = (smooth, n_adjust, n_outer)
        self._cache: dict = {}
        # structural dependency of the geometry on each input entry
        self._dep = []
        for i in range(len(symbols)):
            cols = set()
            for o in range(geometry.n_out()):
                cols.update(geometry.jac_sparsity(o, i).get_col())
            self._dep.append(sorted(cols))
        self._derivatives: list = []
        self.construct(name, {})

    def get_n_in(self):
        return len(self._symbols)

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return self._symbols[i]

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1)

    def length(self, args) -> float:
        """The length (m) at numeric inputs ``args``."""
        vals = self._geo.call([ca.DM(a) for a in args])
        n_pos, conds, bodies = self._layout
        pos = vals[:n_pos]
        act, k = [], n_pos
        for c in conds:
            if c:
                act.append(vals[k])
                k += 1
            else:
                act.append(None)
        frames = {}
        for b in bodies:
            frames[b] = (vals[k], vals[k + 1])
            k += 2
        smooth, n_adjust, n_outer = self._opts
        L = _wrapped_length(self._path, frames, pos, act, ca.DM(0), smooth, n_adjust,
                            n_outer, self._cache, None, prune=True)
        return float(L)

    def eval(self, args):
        return [ca.DM(self.length(args))]

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        dep = self._dep[iind]
        return ca.Sparsity.triplet(1, self._symbols[iind].nnz(), [0] * len(dep), dep)

    def has_forward(self, nfwd):
        return True

    def get_forward(self, nfwd, name, inames, onames, opts):
        fd = _NumericPathForward(name, self, nfwd)
        self._derivatives.append(fd)   # casadi holds callbacks by reference only
        return fd


class _NumericPathForward(ca.Callback):
    """Forward derivatives of a :class:`_NumericPath` by central differences."""

    def __init__(self, name, base: _NumericPath, nfwd: int):
        ca.Callback.__init__(self)
        self._base = base
        self._nfwd = int(nfwd)
        self.construct(name, {})

    def get_n_in(self):
        return 2 * self._base.get_n_in() + 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        n = self._base.get_n_in()
        if i < n:
            return self._base.get_sparsity_in(i)
        if i == n:
            return ca.Sparsity.dense(1, 1)
        return ca.Sparsity.dense(self._base.get_sparsity_in(i - n - 1).numel(),
                                 self._nfwd)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self._nfwd)

    def eval(self, args):
        base = self._base
        n = base.get_n_in()
        x = [np.array(a, dtype=float).reshape(-1) for a in args[:n]]
        seeds = [np.array(a, dtype=float).reshape(x[i].size, self._nfwd, order="F")
                 for i, a in enumerate(args[n + 1:])]
        out = np.zeros(self._nfwd)
        h = NUMERIC_PATH_STEP
        for d in range(self._nfwd):
            # only the entries the geometry depends on move the length
            v = [np.zeros_like(xi) for xi in x]
            for i in range(n):
                dep = base._dep[i]
                v[i][dep] = seeds[i][dep, d]
            norm = math.sqrt(sum(float(vi @ vi) for vi in v))
            if norm == 0.0:
                continue
            plus = base.length([xi + h * vi / norm for xi, vi in zip(x, v)])
            minus = base.length([xi - h * vi / norm for xi, vi in zip(x, v)])
            out[d] = (plus - minus) / (2 * h) * norm
        return [ca.DM(out).T]


def _numeric_path_length(path, frames, pos, act, smooth, n_adjust, n_outer):
    """The length of ``path`` through a :class:`_NumericPath` callback (MX)."""
    bodies = []
    for w in path.wraps:
        b = path.wrap_objects[w.wrap_object].body
        if b not in frames:
            raise ModelError(f"wrap object {w.wrap_object} is fixed in {b!r}, which is "
                             "not a body of the model", where=path.name)
        if b not in bodies:
            bodies.append(b)
    outs = list(pos) + [a for a in act if a is not None]
    for b in bodies:
        outs += [frames[b][0], frames[b][1]]
    outs = [ca.MX(o) for o in outs]
    symbols = ca.symvar(ca.veccat(*outs))
    geometry = ca.Function(f"{path.name}_geometry".replace("-", "_"), symbols, outs)
    layout = (len(pos), [a is not None for a in act], bodies)
    cb = _NumericPath(f"{path.name}_length".replace("-", "_"), path, symbols, geometry,
                      layout, smooth, n_adjust, n_outer)
    _CALLBACKS.append(cb)
    return cb(*symbols)


def path_lengths(paths: Sequence[GeometryPath], frames, q, coordinate_names,
                 smooth: bool = False, **options):
    """Column of :func:`path_length` for several paths (wrap kernels shared)."""
    cache: dict = {}
    out = []
    for p in paths:
        # the graphs are built in Python, mostly inside casadi's wrappers, where an
        # interrupt is only recorded: act on it per path (swimopt.core.lifecycle)
        lifecycle.check()
        out.append(path_length(p, frames, q, coordinate_names, smooth, _cache=cache,
                               **options))
    return ca.vertcat(*out)


def moment_arms(lengths: Expr, q: Expr) -> Expr:
    """Moment arms ``r = -dl/dq`` (n_paths x n_q) by AD; q may be the independent
    coordinates when ``lengths`` was built from q_full(q) (couplers chain through)."""
    return -ca.jacobian(lengths, q)


def lengthening_speed(lengths: Expr, q: Expr, qdot: Expr) -> Expr:
    """``dl/dt = (dl/dq) qdot`` (m/s) by forward AD."""
    return ca.jtimes(lengths, q, qdot)


def rigid_root_coordinates(skeleton, paths: Sequence[GeometryPath]) -> tuple[str, ...]:
    """Coordinates that no path length depends on: those of the joint between ground and
    the model's only root body, when no path point or wrap object is fixed in ground
    and no coupler involves them (a rigid motion of the whole model leaves every length
    unchanged).

    Building the lengths from frames computed with these coordinates at 0 gives the same
    values (to round-off), structurally zero moment arms for them, and smaller graphs
    (Gait2392: 42.7k instead of 70.7k instructions for lengths and moment arms).

    Parameters
    ----------
    skeleton : swimopt.physics.multibody.Skeleton (anything with ``joints`` and ``couplers``)
    paths : sequence of GeometryPath
    """
    roots = [j for j in skeleton.joints if j.parent == "ground"]
    if len(roots) != 1:
        return ()
    if any("ground" in p.bodies for p in paths):
        return ()
    coords = tuple(roots[0].coordinates)
    for c in getattr(skeleton, "couplers", ()):
        if c.dependent in coords or any(i in coords for i in c.independent):
            return ()
    return coords


def path_kinematics_function(paths: Sequence[GeometryPath], poses, coordinate_names,
                             *, coupling=None, n_independent: int | None = None,
                             fixed_coordinates: Sequence[str] = (), symbol=ca.SX,
                             name: str = "path_kinematics", smooth: bool = False,
                             **options) -> ca.Function:
    """Named casadi Function ``name(q, qd) -> (lMT, r, lMT_dot)``.

    Parameters
    ----------
    paths : sequence of GeometryPath
    poses : callable
        ``poses(q_full) -> frames`` (e.g. ``lambda q: frame_transforms(skel, q)``).
    coordinate_names : sequence of str
        Names of the entries of q_full.
    coupling : callable, optional
        ``coupling(q_ind) -> q_full`` for models with coordinate couplers; then the
        inputs q, qd are the independent coordinates (``n_independent`` of them) and the
        moment arms are ``-dl/dq_ind``, the coupler chain included.
    fixed_coordinates : sequence of str
        Coordinates set to 0 before ``poses`` (see :func:`rigid_root_coordinates`; only
        valid for coordinates the lengths do not depend on).
    symbol : casadi.SX or casadi.MX
    **options
        Passed to :func:`path_length` (``coordinate_ranges``, ``smooth_width``, ...).

    Returns
    -------
    casadi.Function
        lMT (n_paths, 1) m; r (n_paths, n_q) m or m/m; lMT_dot (n_paths, 1) m/s.
    """
    nf = len(coordinate_names)
    nq = nf if coupling is None else int(n_independent)
    q = symbol.sym("q", nq)
    qd = symbol.sym("qd", nq)
    qfull = q if coupling is None else coupling(q)
    if fixed_coordinates:
        fixed = set(fixed_coordinates)
        qfull = ca.vertcat(*[0 if n in fixed else qfull[i]
                             for i, n in enumerate(coordinate_names)])
    frames = poses(qfull)
    L = path_lengths(paths, frames, qfull, coordinate_names, smooth, **options)
    return ca.Function(name, [q, qd], [L, moment_arms(L, q), lengthening_speed(L, q, qd)],
                       ["q", "qd"], ["lMT", "r", "lMT_dot"])
