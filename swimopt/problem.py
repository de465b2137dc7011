"""Declarative problem files: what to solve, as a small strict TOML value.

A problem file has a ``[problem]`` table (``name``, ``kind``, ``description``) and one
table named after its kind with that kind's settings. Unknown or missing keys are errors
naming the key path. Paths inside a problem file are relative to the file; the prefix
``shared:`` means the reference folder (``SWIMOPT_SHARED``, default ``../shared``), so
validation problems can point at OpenSim's example data without copying it.

Each kind registers a parser (TOML section → frozen settings value) and a runner
(settings → :class:`swimopt.result.Result`); :func:`run_problem` is what ``swimopt run``
calls. The runners live next to the physics they use; this module only knows the kinds.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from .config import Section, read_toml
from .errors import ConfigError, MissingFileError

__all__ = ["Problem", "load_problem", "register_kind", "run_problem", "resolve_path",
           "KINDS"]


@dataclass(frozen=True)
class Problem:
    """A parsed problem file."""

    name: str
    kind: str
    description: str
    settings: Any
    text: str
    path: Path | None

    @property
    def base_dir(self) -> Path:
        return self.path.parent if self.path else Path.cwd()


@dataclass(frozen=True)
class _Kind:
    parse: Callable[[Section, Path], Any]
    run: Callable[..., Any]
    help: str


KINDS: dict[str, _Kind] = {}


def register_kind(name: str, parse: Callable[[Section, Path], Any],
                  run: Callable[..., Any], help: str = "") -> None:
    """Register a problem kind: ``parse(section, base_dir) -> settings`` and
    ``run(problem, progress) -> Result``."""
    KINDS[name] = _Kind(parse, run, help)


def _load_kinds() -> None:
    # Importing the modules that define kinds registers them (kept lazy: casadi etc.).
    from . import runs  # noqa: F401


def resolve_path(text: str, base_dir: Path, where: str, must_exist: bool = True) -> Path:
    """A path from a problem file: relative to the file, or ``shared:...``."""
    if text.startswith("shared:"):
        from .shared import shared_dir

        root = shared_dir()
        if root is None:
            raise MissingFileError("the reference folder ../shared is absent", where=where,
                                   hint="set SWIMOPT_SHARED to its location")
        path = root / text[len("shared:"):].lstrip("/")
    else:
        path = Path(text)
        if not path.is_absolute():
            path = base_dir / path
    if must_exist and not path.exists():
        raise MissingFileError(f"file not found: {path}", where=where,
                               hint="paths are relative to the problem file")
    return path


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file."""
    path = Path(path)
    if not path.exists():
        raise MissingFileError(f"problem file not found: {path}", where=str(path))
    _load_kinds()
    data = read_toml(path)
    root = Section(data, f"{path.name}: ")
    head = root.section("problem")
    name = head.get("name", str)
    kind = head.get("kind", str)
    description = head.get("description", str, "")
    head.done()
    if kind not in KINDS:
        raise ConfigError(f"unknown problem kind {kind!r}", where=f"{path.name}: problem.kind",
                          expected=", ".join(sorted(KINDS)))
    if not name or not all(c.isalnum() or c in "_-" for c in name):
        raise ConfigError(f"problem name {name!r} is not a simple identifier",
                          where=f"{path.name}: problem.name",
                          hint="use letters, digits, _ and -: it names the result folder")
    section = root.section(kind)
    settings = KINDS[kind].parse(section, path.parent)
    section.done()
    root.done()
    return Problem(name=name, kind=kind, description=description, settings=settings,
                   text=path.read_text(encoding="utf-8"), path=path.resolve())


def run_problem(problem: Problem, progress: Callable[[str], None] | None = None):
    """Solve ``problem`` and return its Result (never writes files)."""
    _load_kinds()
    return KINDS[problem.kind].run(problem, progress or (lambda msg: None))
