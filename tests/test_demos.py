"""Every demo runs (and passes its own verification block) serially and under mpiexec -n 2."""

from pathlib import Path

import pytest

from conftest import ROOT, run_script

DEMOS = sorted((ROOT / "demos").glob("*.py"))


@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
@pytest.mark.parametrize("ranks", [1, 2])
def test_demo_runs(demo: Path, ranks: int, tmp_path):
    run_script(demo.read_text(), tmp_path, ranks=ranks, timeout=600)  # fails on a non-zero exit
