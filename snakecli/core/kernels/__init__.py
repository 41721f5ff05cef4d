"""Compiled per-sample kernels (numba), where Python's call overhead dominates the maths.

The kernels: forward kinematics + J_h of one configuration (:mod:`.chain`), the whole damped
least-squares solve of one sample (:mod:`.dls`), the per-sample cable → joint inverse of
``simulate`` (:mod:`.cable_inverse`) and the tip's position and velocity of joint trajectories
(:mod:`.tip`). Each is the same maths as a numpy function that stays the
oracle in the tests and the fallback here: a missing numba, a broken compiler, or
``SNAKE_NO_NUMBA=1`` in the environment never break the tool, they only make it slower.

The pattern (README, "Architecture"), for a new kernel: a module in this package whose body
is plain Python on numpy arrays and scalars (no objects), decorated ``@kernel``; its caller
asks :func:`compiled` for it and uses the numpy function when it gets None::

    from snakecli.core import kernels
    fn = kernels.compiled("dls", "solve")       # the compiled function, or None
    if fn is None: ...numpy path...

:func:`compiled` imports the module, compiles (or loads from the cache) and runs nothing else:
the first call of a kernel in a fresh cache compiles it (a few seconds, measured by
``tests/benchmarks/bench_kernels.py``); later processes load the machine code from the cache.

The cache (numba's ``cache=True``) is kept out of the installed package, which may be read-only:
``$NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/snakecli/numba`` (``~/.cache/snakecli/numba``),
else numba's own choice (``__pycache__`` beside the source, then its user-wide directory); if no
place is writable the kernels are compiled in every process instead of cached.
"""

from __future__ import annotations

import importlib
import os
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any, Callable

#: environment variable that turns the compiled kernels off (any value but "", "0")
DISABLE = "SNAKE_NO_NUMBA"

_lock = threading.Lock()
_state: dict[str, Any] = {"numba": None, "reason": None, "cache_dir": None}
_compiled: dict[tuple[str, str], Callable | None] = {}


def _disabled_by_env() -> bool:
    return os.environ.get(DISABLE, "") not in ("", "0")


def _cache_dir() -> str | None:
    """A writable directory for numba's cache outside the package, or None."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    for candidate in (Path(base) / "snakecli" / "numba", Path(tempfile.gettempdir()) / f"snakecli-numba-{os.getuid()}"):
        try:
            candidate.mkdir(parents=True, exist_ok=True)
            probe = tempfile.NamedTemporaryFile(dir=candidate, prefix=".probe-")
            probe.close()
            return str(candidate)
        except OSError:
            continue
    return None


def _numba():
    """The numba module, set up (cache directory), or None with the reason kept."""
    if _state["numba"] is not None or _state["reason"] is not None:
        return _state["numba"]
    if _disabled_by_env():
        _state["reason"] = f"{DISABLE} is set"
        return None
    from snakecli.core.rawlapack import preload_for_numba

    preload_for_numba()  # numba's BLAS lookup without importing scipy.linalg (README, "Speed")
    try:
        import numba
        from numba.core import config
    except Exception as exc:  # not installed, or broken (llvmlite without its library, …)
        _state["reason"] = f"numba cannot be imported ({exc.__class__.__name__}: {exc})"
        return None
    where = _cache_dir()
    if where is not None and not config.CACHE_DIR:
        config.CACHE_DIR = where  # numba's UserProvidedCacheLocator reads it when a kernel is decorated
    _state["cache_dir"] = config.CACHE_DIR or None
    _state["numba"] = numba
    return numba


def kernel(fn: Callable) -> Callable:
    """Mark a kernel function (plain Python; compiled with the rest of its module by :func:`compiled`,
    which also rebinds the module's name to the compiled one, so kernels may call each other)."""
    fn.__snake_kernel__ = True
    return fn


def _compile_module(numba, module: str) -> None:
    """Compile the kernels of ``module`` and rebind its names to them; kernels it imports from
    another module of the package are that module's compiled ones."""
    if (module, None) in _compiled:
        return
    mod = importlib.import_module(f"{__name__}.{module}")
    for attr, fn in list(vars(mod).items()):
        if not callable(fn) or hasattr(fn, "py_func") or not getattr(fn, "__snake_kernel__", False):
            continue
        home = fn.__module__
        if home != mod.__name__:  # imported from a sibling: compile it there, use that one
            _compile_module(numba, home.rsplit(".", 1)[1])
            setattr(mod, attr, getattr(importlib.import_module(home), fn.__name__))
            continue
        try:
            jitted = numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
        except RuntimeError:  # "cannot cache function": no writable cache anywhere
            jitted = numba.njit(cache=False, nogil=True, error_model="numpy")(fn)
        setattr(mod, attr, jitted)
    _compiled[(module, None)] = None


def compiled(module: str, name: str) -> Callable | None:
    """The compiled ``snakecli.core.kernels.<module>.<name>``, or None (numba off or failed).

    The module's ``warm_<name>(fn)``, if it has one, is called once with the compiled function: it
    compiles (or loads from the cache) for the argument types the callers use, so that a failing
    compiler shows here, where the numpy path can still take over.
    """
    key = (module, name)
    if key in _compiled:
        return _compiled[key]
    with _lock:
        if key in _compiled:
            return _compiled[key]
        fn = None
        numba = _numba()
        if numba is not None:
            try:
                _compile_module(numba, module)
                mod = importlib.import_module(f"{__name__}.{module}")
                fn = getattr(mod, name)
                warm = getattr(mod, f"warm_{name}", None)
                if warm is not None:
                    warm(fn)
            except Exception as exc:  # a compiler that fails must not break the tool
                _state["reason"] = f"compiling {module}.{name} failed ({exc.__class__.__name__}: {exc})"
                fn = None
        _compiled[key] = fn
        return fn


#: CPU seconds a process pays to start numba and load cached kernels (its import and target context,
#: measured ~0.43 s on the 2-core machine against numpy + scipy.linalg: ``tests/benchmarks/bench_kernels.py``)
STARTUP_S = 0.45


def worth(numpy_seconds_saved: float) -> bool:
    """Whether compiling pays here: numba is running in this process already, or the work would
    save more than starting it costs (:data:`STARTUP_S`). Callers estimate what the numpy path
    would cost beyond the kernel's (a T = 10 ms square plans faster on numpy as a whole command)."""
    if _state["numba"] is not None or "numba" in sys.modules:
        return True
    return numpy_seconds_saved > STARTUP_S


def cached(module: str, name: str) -> bool | None:
    """Whether numba's cache seems to hold ``module.name`` already (its index file is there; best
    effort: a stale one, after the source changed, still counts), so that a caller can say a long
    first compilation is coming. None where the kernels are off."""
    if _numba() is None or _state["cache_dir"] is None:
        return None
    try:
        return any(Path(_state["cache_dir"]).glob(f"*/{module}.{name}-*.nbi"))
    except OSError:
        return False


def status() -> dict[str, Any]:
    """Whether the kernels are on, why not, and where their cache is (for reports and benchmarks)."""
    numba = _numba()
    return {"numba": getattr(numba, "__version__", None), "enabled": numba is not None and _state["reason"] is None,
            "reason": _state["reason"], "cache_dir": _state["cache_dir"]}
