"""Every demo runs serially and under mpiexec -n 2: the chapter demos built on scenes with
``--smoke`` (every case, a few steps, same code path, tables written), the others as they are
(they pass their own verification block)."""

from pathlib import Path

import pytest

from conftest import ROOT, run_script

DEMOS = sorted((ROOT / "demos").glob("*.py"))


@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
@pytest.mark.parametrize("ranks", [1, 2])
def test_demo_runs(demo: Path, ranks: int, tmp_path):
    text = demo.read_text()
    smoke = "demo_arguments" in text
    args = ("--smoke", "--out", "smoke") if smoke else ()
    run_script(text, tmp_path, ranks=ranks, timeout=600, args=args)  # fails on a non-zero exit
    if smoke:
        assert list((tmp_path).glob("smoke*/**/results.md")) or list(tmp_path.glob("smoke*/results.md")), \
            "a chapter demo writes its results table"
