"""C code generation of casadi Functions with an on-disk cache (the one place that does it).

``compiled(f)`` generates C for ``f`` with casadi's CodeGenerator, compiles it with the
system C compiler into a shared library and loads it as ``casadi.external``. Libraries
are cached by a hash of the function's serialisation, the casadi version and the
compiler flags, in ``$SWIMOPT_CACHE`` (default ``~/.cache/swimopt``), so a second run
pays nothing; they are written atomically, so concurrent processes never load a
half-written library. ``compiled`` returns ``f`` itself (interpreted) when
``SWIMOPT_JIT=0``, when no compiler is found, or when compilation fails or times out.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

__all__ = ["compiled", "cache_dir"]


def cache_dir() -> Path:
    path = Path(os.environ.get("SWIMOPT_CACHE", Path.home() / ".cache" / "swimopt"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def compiled(f: ca.Function, *, flags: str = "-O1", derivatives: bool = False,
             cache: str | Path | None = None, timeout: float = 900.0) -> ca.Function:
    """Return ``f`` compiled to native code (cached); ``f`` itself if that is not possible.

    Parameters
    ----------
    f : casadi.Function
        An SX or MX function without callbacks.
    flags : str
        Compiler flags. ``-O1`` compiles large functions several times faster than
        ``-O2`` for most of the speed.
    derivatives : bool
        Also generate the derivative functions casadi may ask for. Off by default:
        compile the Jacobian you need as a Function of its own, which is much cheaper.
    cache : path, optional
        Cache folder (default :func:`cache_dir`).
    timeout : float, s
        Give up compiling after this long (and use ``f``).
    """
    if os.environ.get("SWIMOPT_JIT", "1") == "0":
        return f
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc or not shutil.which(cc):
        warnings.warn("no C compiler found; using the casadi virtual machine instead")
        return f
    folder = Path(cache) if cache is not None else cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    key = hashlib.sha256("|".join((f.serialize(), ca.__version__, flags,
                                   str(derivatives))).encode()).hexdigest()[:24]
    lib = folder / f"{f.name()}_{key}.so"
    if not lib.exists():
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            src = f"{f.name()}_{key}.c"
            gen = ca.CodeGenerator(src, {"with_header": False})
            gen.add(f, derivatives)
            gen.generate(tmp + os.sep)
            out = Path(tmp) / lib.name
            try:
                subprocess.run([cc, "-shared", "-fPIC", *flags.split(), "-o", str(out),
                                str(Path(tmp) / src), "-lm"], check=True,
                               capture_output=True, text=True, timeout=timeout)
            except (OSError, subprocess.SubprocessError) as exc:
                warnings.warn(f"compiling {f.name()} failed ({str(exc)[:200]}); using the "
                              "casadi virtual machine instead")
                return f
            os.replace(out, lib)          # same file system: atomic
    return ca.external(f.name(), str(lib))
