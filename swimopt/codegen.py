"""C code generation of casadi Functions with an on-disk cache.

``compiled(f)`` generates C for ``f`` (and, with ``derivatives=True``, for the derivative
functions casadi asks for: forward/reverse/Jacobian/Hessian, generated with f), compiles
it with the system C compiler into a shared library and loads it as
``casadi.external``. Libraries are cached by a hash of the function's serialisation, the
casadi version and the compiler flags, in ``$SWIMOPT_CACHE`` (default
``~/.cache/swimopt``), so a second run pays nothing. When no compiler is available the
original function is returned and a warning says why.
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
             compiler: str | None = None) -> ca.Function:
    """Return ``f`` compiled to native code (cached); ``f`` itself if compilation fails.

    Parameters
    ----------
    f : casadi.Function
        An SX or MX function without callbacks.
    flags : str
        Compiler flags. ``-O1`` compiles large functions several times faster than
        ``-O2`` for most of the speed.
    derivatives : bool
        Also generate the derivative functions, so that AD of the compiled function
        (Jacobians, Hessians in an NLP) is compiled too. Off by default: compile the
        Jacobian you need as a Function of its own instead, which is much cheaper.
    """
    cc = compiler or os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        warnings.warn("no C compiler found; using the casadi virtual machine instead")
        return f
    key = hashlib.sha256(f.serialize().encode() + ca.__version__.encode()
                         + flags.encode() + bytes([derivatives])).hexdigest()[:20]
    lib = cache_dir() / f"{f.name()}_{key}.so"
    if not lib.exists():
        with tempfile.TemporaryDirectory() as tmp:
            src = f"{f.name()}_{key}.c"
            gen = ca.CodeGenerator(src, {"with_header": False})
            gen.add(f, derivatives)
            gen.generate(tmp + os.sep)
            tmp_lib = Path(tmp) / "lib.so"
            r = subprocess.run([cc, "-shared", "-fPIC", *flags.split(), "-o", str(tmp_lib),
                                str(Path(tmp) / src), "-lm"], capture_output=True, text=True)
            if r.returncode != 0:
                warnings.warn(f"compiling {f.name()} failed ({r.stderr[:300]}); using the "
                              "casadi virtual machine instead")
                return f
            # Atomic move so that concurrent processes never load a half-written library.
            part = lib.with_suffix(f".so.{os.getpid()}")
            shutil.copyfile(tmp_lib, part)
            os.replace(part, lib)
    return ca.external(f.name(), str(lib))
