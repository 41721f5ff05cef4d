"""Light imports on every command path (README, "Architecture"): help needs no numpy or scipy, and the
evaluation package does not pull scipy.signal / scipy.stats (0.7 s) in."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("numpy", "scipy", "mcap", "canopen", "can", "matplotlib", "numba", "orjson")


def imported_after(code: str) -> set[str]:
    probe = code + "\nimport sys; print(','.join(sorted(m for m in sys.modules)))"
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return set(r.stdout.strip().splitlines()[-1].split(","))


@pytest.mark.parametrize("command", ["plan", "simulate", "measure", "evaluate", "stream"])
def test_command_help_imports_nothing_heavy(command):
    mods = imported_after(f"from snakecli.cli.app import main; main([{command!r}, '--help'])")
    assert not {m for m in mods if m.split(".")[0] in HEAVY}


def test_evaluation_does_not_pull_scipy_signal_or_stats():
    mods = imported_after("from snakecli.core.evaluation import evaluate_accuracy, compare_trials, estimate_time_offset")
    assert not mods & {"scipy.signal", "scipy.stats"}
    light = imported_after("import snakecli.core.evaluation.polyline")
    assert not {m for m in light if m.startswith("scipy")}


def test_planner_blas_without_scipy_linalg_are_scipys_own_routines():
    """The IK loop's and the chain's BLAS/LAPACK come without ``scipy.linalg``'s import (its array-API
    layer loads numpy.random, numpy.f2py, numpy.testing: README, "Speed") and are the very function
    objects ``scipy.linalg.blas`` / ``.lapack`` export once it is imported."""
    names = ("ddot", "dgemv", "dsyrk", "idamax", "dposv", "dtbtrs")
    code = ("import sys\nfrom snakecli.core.rawlapack import routines\n"
            f"r = routines(*{names!r})\nassert 'scipy.linalg' not in sys.modules, 'imported'\n"
            "import scipy.linalg.blas as b, scipy.linalg.lapack as l\n"
            f"assert all(f is getattr(b, n, None) or f is getattr(l, n, None) for f, n in zip(r, {names!r}))\n"
            "import numpy as np\nassert float(r[0](np.arange(3.0), np.arange(3.0))) == 5.0")
    mods = imported_after(code)
    assert "scipy.linalg" in mods  # imported by the probe's second half only


def test_planning_on_the_numpy_path_does_not_import_scipy_linalg():
    """A two-level plan of a small square on the numpy IK loop (numba off): no ``scipy.linalg``."""
    import os

    code = ("from snakecli.io.profile import load_profile\nfrom snakecli.io.paths import parse_path\n"
            "from snakecli.core.two_level import plan_two_level\n"
            "sq = 'x,y,z\\n-10,-10,1225\\n10,-10,1225\\n10,10,1225\\n-10,-10,1225\\n'\n"
            "p = plan_two_level(load_profile('snake24').robot, parse_path(sq, name='sq.csv'))\n"
            "import sys; assert p.samples > 10\n"
            "print(','.join(sorted(m for m in sys.modules)))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**os.environ, "SNAKE_NO_NUMBA": "1"})
    assert r.returncode == 0, r.stderr
    mods = set(r.stdout.strip().splitlines()[-1].split(","))
    assert "scipy.linalg._fblas" in mods  # the loop ran on SciPy's BLAS
    assert not {m for m in mods if m.startswith("scipy.linalg") and m not in ("scipy.linalg._fblas", "scipy.linalg._flapack")}
    assert not mods & {"numpy.f2py", "numpy.testing"}


def test_numba_starts_without_importing_scipy_linalg():
    """numba's numpy support looks BLAS up in ``scipy.linalg.cython_blas``: loaded from its file
    beforehand (``rawlapack.preload_for_numba``), it costs no ``scipy.linalg`` import; the kernel
    still runs, the same as its numpy oracle."""
    code = ("import numpy as np\nfrom snakecli.core import kernels\nfrom snakecli.core.kinematics import tip_motion\n"
            "from snakecli.io.profile import load_profile\n"
            "if kernels.compiled('tip', 'tip_motion') is not None:\n"
            "    g = load_profile('snake24').robot.geometry\n"
            "    th = np.random.default_rng(0).normal(0, 0.05, (200, 2 * g.sections)); v = th[::-1].copy()\n"
            "    a = tip_motion(th, v, g); b = tip_motion(th, v, g, compiled=False)\n"
            "    assert np.allclose(a[0], b[0], rtol=0, atol=1e-9) and np.allclose(a[1], b[1], rtol=0, atol=1e-9)\n"
            "    print('compiled')")
    mods = imported_after(code)
    if "numba" in mods:
        assert "scipy.linalg" not in mods and "scipy.linalg.cython_blas" in mods


def test_the_cli_shortens_openblas_idle_spin_before_numpy_loads():
    """``snake`` sets OPENBLAS_THREAD_TIMEOUT (the idle threads' spin, 2^n cycles) before numpy loads
    its OpenBLAS, unless the environment has one; the threads stay, and so do the results: a
    threaded dot product of 3 M numbers is the same bits with the default spin and the short one."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_THREAD_TIMEOUT"}

    def out(code: str, **extra: str) -> str:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**env, **extra})
        assert r.returncode == 0, r.stderr
        return r.stdout.strip()

    probe = "import os, sys, snakecli.cli.app; print(os.environ['OPENBLAS_THREAD_TIMEOUT'], 'numpy' in sys.modules)"
    assert out(probe) == "18 False"
    assert out(probe, OPENBLAS_THREAD_TIMEOUT="25") == "25 False"
    dot = ("import numpy as np; x = np.random.default_rng(0).normal(size=3_000_000); "
           "print(np.dot(x, x).hex(), np.dot(x[::2], x[1::2]).hex())")
    assert out("import snakecli.cli.app\n" + dot) == out(dot)
