"""The demos' task farm :func:`rbc_fem.runs.run_cases`: every case runs once, on one rank, on
``MPI.COMM_SELF``; all ranks get all results in order; a failing case fails every rank."""

import json

import pytest

from conftest import run_script

FARM = """
import json, sys
from rbc_fem._dolfinx import MPI
from rbc_fem.runs import run_cases

comm = MPI.COMM_WORLD
fail = len(sys.argv) > 1

def run_one(case, sub):
    if fail and case == 3:
        raise ValueError("case three is bad")
    return {"case": case, "square": case * case, "rank": comm.rank, "sub_size": sub.size}

try:
    res = run_cases(run_one, list(range(5)), comm)
    out = {"results": res}
except RuntimeError as e:
    out = {"error": str(e)}
json.dump(out, open(f"farm_{comm.size}_{comm.rank}.json", "w"))
"""


@pytest.mark.parametrize("ranks", [1, 2])
def test_run_cases_farms_the_cases_over_the_ranks(tmp_path, ranks):
    run_script(FARM, tmp_path, ranks=ranks)
    for rank in range(ranks):
        res = json.loads((tmp_path / f"farm_{ranks}_{rank}.json").read_text())["results"]
        assert [r["case"] for r in res] == [0, 1, 2, 3, 4]
        assert [r["square"] for r in res] == [0, 1, 4, 9, 16]
        assert all(r["sub_size"] == 1 for r in res)                  # each case on COMM_SELF
        assert [r["rank"] for r in res] == [i % ranks for i in range(5)]  # round robin


def test_run_cases_raises_a_failing_case_on_every_rank(tmp_path):
    run_script(FARM, tmp_path, ranks=2, args=("fail",))
    for rank in range(2):
        err = json.loads((tmp_path / f"farm_2_{rank}.json").read_text())["error"]
        assert "case 3" in err and "rank 1" in err and "case three is bad" in err


def test_run_cases_serial_keeps_the_original_exception(tmp_path):
    res = run_script(FARM.replace("except RuntimeError", "except KeyError"), tmp_path, ranks=1,
                     args=("fail",), check=False)
    assert res.returncode != 0 and "ValueError: case three is bad" in res.stderr


IDLE = """
import json, time
from rbc_fem._dolfinx import MPI
from rbc_fem.runs import run_cases

comm = MPI.COMM_WORLD

def run_one(case, sub):
    t0 = time.process_time()
    if case == 0:                       # rank 0: 2 s of computing; rank 1's case is instant
        while time.process_time() - t0 < 2.0:
            pass
    return case

c0 = time.process_time()
run_cases(run_one, [0, 1], comm)
json.dump({"cpu": time.process_time() - c0}, open(f"idle_{comm.rank}.json", "w"))
"""


def test_run_cases_a_rank_that_finished_early_waits_without_spinning(tmp_path):
    """MPICH's blocking collectives busy-poll: a rank waiting in them for the others would take a
    core from them. The rank with the instant case spends well under the 2 s of the other's."""
    def cpu(script):
        run_script(script, tmp_path, ranks=2)
        return [json.loads((tmp_path / f"idle_{r}.json").read_text())["cpu"] for r in (0, 1)]

    busy, idle = cpu(IDLE)
    # negative control: without the sleeping wait the idle rank spins in the gather
    _, spinning = cpu(IDLE.replace("comm = MPI.COMM_WORLD", "comm = MPI.COMM_WORLD\n"
                                   "import rbc_fem.runs as R\nR._idle_wait = lambda comm: None"))
    print("CPU s: computing rank", busy, "waiting rank", idle, "waiting rank without the sleeping wait", spinning)
    assert busy >= 2.0 and idle < 0.5 and spinning > 1.0
