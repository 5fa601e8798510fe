"""Shared helpers for the tests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def mpiexec() -> str:
    exe = Path(sys.executable).with_name("mpiexec")
    return str(exe) if exe.exists() else "mpiexec"


def run_script(code: str, tmp_path: Path, ranks: int = 1, timeout: int = 300, args=(),
               check: bool = True) -> subprocess.CompletedProcess:
    """Run ``code`` as a script (serially or under mpiexec -n ranks); fail with its output on error
    (``check=False``: return the result whatever its exit status)."""
    script = tmp_path / "script.py"
    script.write_text(code)
    cmd = [sys.executable, str(script), *args]
    if ranks > 1:
        cmd = [mpiexec(), "-n", str(ranks), *cmd]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=tmp_path, env=env)
    if check and res.returncode != 0:
        pytest.fail(f"{' '.join(cmd)} failed ({res.returncode}):\n{res.stdout}\n{res.stderr}")
    return res


def rates(h, e) -> np.ndarray:
    """Observed convergence rates log(e_i/e_{i+1}) / log(h_i/h_{i+1})."""
    h, e = np.asarray(h, float), np.asarray(e, float)
    return np.log(e[:-1] / e[1:]) / np.log(h[:-1] / h[1:])


def serial_and_two_ranks(code: str, tmp_path: Path, name: str = "X", args=()) -> tuple:
    """Run ``code`` serially and on 2 ranks; it writes ``{name}_{size}.json`` on rank 0. Returns both arrays."""
    import json

    run_script(code, tmp_path, ranks=1, args=args)
    run_script(code, tmp_path, ranks=2, args=args)
    return tuple(np.array(json.loads((tmp_path / f"{name}_{n}.json").read_text())) for n in (1, 2))


def semi_implicit_vs_explicit(system, model, X0, T: float, ref_dt: float, dts, **options) -> list[float]:
    """Node positions at time T of the semi-implicit coupling at each Δt in ``dts`` against the
    explicit scheme at ``ref_dt`` (both on the Lie step, no advection, from rest): the errors
    max|X - X_ref| relative to the reference's displacement max|X_ref - X0|. ``options`` go to
    SemiImplicitIB (tight GMRES tolerances, so that the errors are the time step's)."""
    from rbc_fem.fluid import LieSplitting
    from rbc_fem.ib.explicit import ExplicitIB
    from rbc_fem.ib.implicit import SemiImplicitIB

    ref = ExplicitIB(LieSplitting(system, ref_dt, advection=False), model, X0)
    for _ in range(int(round(T / ref_dt))):
        ref.step()
    errs = []
    for dt in dts:
        ib = SemiImplicitIB(LieSplitting(system, dt, advection=False), model, X0, **options)
        for _ in range(int(round(T / dt))):
            ib.step()
        errs.append(float(np.abs(ib.X - ref.X).max() / np.abs(ref.X - X0).max()))
    return errs
