"""Readers of Swumsuit project files (REFERENCE.md §2.2), one section per file type.

- ``body_geometry.dat`` -> :class:`swimopt.body.Body` (:func:`read_body_geometry`).
- ``joint_motion.dat``, ``analysis_settings.dat``: later (own sections below).

swimopt reads the published file layouts only; no Swumsuit code is reused.
"""
from __future__ import annotations

import math
from pathlib import Path

from .body import ATTACHMENT_FIELDS, SEGMENT_NAMES, Attachment, Body, Segment
from .errors import FileFormatError, ModelError

__all__ = ["read_body_geometry", "BODY_GEOMETRY_TRAILER"]

#: Names of the 9 trailing lines of body_geometry.dat, file order.
BODY_GEOMETRY_TRAILER = ATTACHMENT_FIELDS + ("height", "mass")


def _numbered_lines(path: Path):
    """Non-empty lines as (line number, stripped text)."""
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise FileFormatError("file not found", where=str(path)) from None
    except UnicodeDecodeError:
        raise FileFormatError("not a text file", where=str(path),
                              expected="UTF-8/ASCII numbers") from None
    return [(i + 1, s.strip()) for i, s in enumerate(text.splitlines()) if s.strip()]


def _parse_float(tok: str, where: str, what: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise FileFormatError(f"{what}: {tok!r} is not a number", where=where) from None
    if not math.isfinite(v):
        raise FileFormatError(f"{what}: {tok!r} is not finite", where=where,
                              expected="a finite number")
    return v


# ----------------------------------------------------------------------------------------
# body_geometry.dat
# ----------------------------------------------------------------------------------------
_SEG_FIELDS = ("root_depth", "root_width", "tip_depth", "tip_width", "length", "density")


def read_body_geometry(path, name: str | None = None) -> Body:
    """Read a Swumsuit ``body_geometry.dat``.

    Layout: 30 non-empty lines. Lines 1–21, one per segment in Swumsuit's order:
    ``root_depth root_width tip_depth tip_width length rel_density`` (semi-axes and length
    divided by the body height, density relative to water). Lines 22–30, one number each:
    the 7 attachment values of :class:`swimopt.body.Attachment` (height-normalised; the
    hip split angle in radians), then the height (m) and the mass (kg).

    Returns
    -------
    Body
        Dimensions in metres (multiplied by the height); ``stated_mass`` = the file's mass.

    Raises
    ------
    FileFormatError
        Wrong line or field count, a non-number, NaN or infinity (``where`` = file:line).
    ModelError
        A zero or negative axis, length, density, height or mass (``where`` = file:line).
    """
    path = Path(path)
    lines = _numbered_lines(path)
    n_seg, n_tail = len(SEGMENT_NAMES), len(BODY_GEOMETRY_TRAILER)
    if len(lines) != n_seg + n_tail:
        last = lines[-1][0] if lines else 0
        raise FileFormatError(
            f"{len(lines)} non-empty lines", where=f"{path}:{last}",
            expected=f"{n_seg} segment lines (6 numbers) and {n_tail} single numbers",
            hint="a segment line may be missing" if len(lines) < n_seg + n_tail else None)
    raw = []
    for k, (lineno, text) in enumerate(lines[:n_seg]):
        where = f"{path}:{lineno}"
        toks = text.split()
        if len(toks) != len(_SEG_FIELDS):
            raise FileFormatError(f"{SEGMENT_NAMES[k]}: {len(toks)} fields", where=where,
                                  expected=f"6 fields {' '.join(_SEG_FIELDS)}")
        vals = [_parse_float(t, where, f"{SEGMENT_NAMES[k]} {f}")
                for t, f in zip(toks, _SEG_FIELDS)]
        for v, f in zip(vals, _SEG_FIELDS):
            if v <= 0:
                raise ModelError(f"{SEGMENT_NAMES[k]} {f} = {v!r} is not positive", where=where,
                                 expected="a positive height-normalised dimension or density")
        raw.append((where, vals))
    tail = {}
    for (lineno, text), key in zip(lines[n_seg:], BODY_GEOMETRY_TRAILER):
        where = f"{path}:{lineno}"
        toks = text.split()
        if len(toks) != 1:
            raise FileFormatError(f"{key}: {len(toks)} fields", where=where,
                                  expected="one number")
        tail[key] = (where, _parse_float(toks[0], where, key))
    for key in ("height", "mass"):
        where, v = tail[key]
        if v <= 0:
            raise ModelError(f"{key} = {v!r} is not positive", where=where,
                             expected="height in m and mass in kg")
    H = tail["height"][1]
    segments = []
    for segname, (where, vals) in zip(SEGMENT_NAMES, raw):
        try:
            segments.append(Segment(segname, *(v * H for v in vals[:5]), vals[5]))
        except ModelError as exc:  # pragma: no cover - positivity checked above
            raise ModelError(exc.what, where=where) from None
    attachment = Attachment(**{k: tail[k][1] * (1.0 if k == "hip_split_angle" else H)
                               for k in ATTACHMENT_FIELDS})
    return Body(name=name or (path.parent.name if path.name == "body_geometry.dat" else path.stem),
                segments=tuple(segments), attachment=attachment, height=H,
                stated_mass=tail["mass"][1], source=f"Swumsuit body_geometry.dat: {path}")


# ----------------------------------------------------------------------------------------
# joint_motion.dat, analysis_settings.dat: to come (issue: Swumsuit motion and settings)
# ----------------------------------------------------------------------------------------
