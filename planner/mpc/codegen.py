"""Optional C code generation of the MPC's NLP functions, compiled once and cached on disk.

With ``MPCSettings(codegen=True)`` the sqpmethod solver evaluates the NLP functions (objective,
constraints, their derivatives and the Gauss-Newton Hessian) from a shared library compiled
with the machine's ``gcc`` instead of CasADi's SX virtual machine. Compiling the ~3 MB of C
takes tens of seconds (NOTES.md: 13-32 s; 69 s at -O1 on the loaded 2-core machine), so the
library is cached under ``$SHEEPDOG_CACHE`` (default ``~/.cache/sheepdog``) in ``mpc/``, keyed
by a hash of the settings that shape the problem and the CasADi version. Nothing is compiled
at import time; the first ``refine``/``warm_up`` of a codegen refiner compiles if the cache
misses. Concurrent builders each compile into a private temporary directory and publish with
an atomic rename, so a half-written library is never loaded.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from planner.errors import InvalidInput
from planner.mpc.problem import MPCProblem
from planner.mpc.solver import DeadlineCallback, solver_options

CFLAGS = ("-O1", "-fPIC", "-shared")
COMPILE_TIMEOUT_S = 900.0


def cache_dir() -> Path:
    """Directory of the compiled libraries (created on demand)."""
    root = os.environ.get("SHEEPDOG_CACHE") or str(Path.home() / ".cache" / "sheepdog")
    return Path(root) / "mpc"


def library_path(problem: MPCProblem) -> Path:
    """Where the library for ``problem`` is (or will be) cached: keyed by a hash of the
    problem-shaping settings, the CasADi version and the compiler flags."""
    version = getattr(ca, "__version__", "unknown")
    key = f"{problem.settings.digest()}|{version}|{' '.join(CFLAGS)}"
    return cache_dir() / f"mpc_sqp_{hashlib.sha256(key.encode()).hexdigest()[:20]}.so"


def compile_library(problem: MPCProblem, callback: DeadlineCallback) -> Path:
    """Return the cached library for ``problem``, compiling it first if needed.

    Raises:
        InvalidInput: no ``gcc`` on PATH, or compilation failed (the message holds gcc's
            error output).
    """
    target = library_path(problem)
    if target.exists():
        return target
    gcc = shutil.which("gcc")
    if gcc is None:
        raise InvalidInput("MPCSettings(codegen=True) needs gcc on PATH; none was found")
    target.parent.mkdir(parents=True, exist_ok=True)
    opts = solver_options("sqpmethod", problem, callback)
    solver = ca.nlpsol("mpc_codegen", "sqpmethod", problem.nlp, opts)
    gen = ca.CodeGenerator("mpc_nlp.c", {"with_header": False})
    gen.add(solver.oracle())  # "nlp": objective and constraints
    for name in solver.get_function():  # nlp_fg, nlp_grad, nlp_jac_fg, nlp_hess_l (GN)
        gen.add(solver.get_function(name))
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        cwd = Path(tmp)
        gen.generate(str(cwd) + os.sep)
        out = cwd / "lib.so"
        proc = subprocess.run(
            [gcc, *CFLAGS, "mpc_nlp.c", "-o", str(out), "-lm"],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=COMPILE_TIMEOUT_S,
            check=False,
        )
        if proc.returncode != 0:
            raise InvalidInput(f"gcc failed to compile the MPC: {proc.stderr[-2000:]}")
        os.replace(out, target)
    return target


def build_codegen_solver(problem: MPCProblem, callback: DeadlineCallback) -> ca.Function:
    """sqpmethod over the compiled library (compiled or loaded from the cache)."""
    lib = str(compile_library(problem, callback))
    opts = solver_options("sqpmethod", problem, callback)
    opts["hess_lag"] = ca.external("nlp_hess_l", lib)
    return ca.nlpsol("mpc_sqpmethod_c", "sqpmethod", lib, opts)
