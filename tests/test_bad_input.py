"""Bad input is refused cleanly before anything is built: scenes, --out, --restart files, the memory
estimate; and a checkpoint write survives SIGTERM/SIGINT (deferred) and SIGKILL (atomic rename).

Every refusal: exit status 2, one message naming the key or argument and the value, no traceback,
``run_scene`` never reached (patched to fail the test if it is)."""

import json
import os
import signal
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from rbc_fem import cli
from rbc_fem.checkpoint import _save as _REAL_SAVE
from rbc_fem.checkpoint import CheckpointError, partial_path, read_checkpoint, write_checkpoint
from rbc_fem.resources import (ResourceError, available_memory_mib, count_unknowns, estimate_memory, parse_size_mib)
from rbc_fem.scene import SceneError, SceneWarning, validate

from conftest import ROOT

BAD = Path(__file__).parent / "bad_scenes"
GOOD = "[domain]\nsize_um = [8.0, 4.0]\nh_um = 0.25\n[time]\ndt = 1e-7\nt_end = 1e-6\n"


class _Reached(Exception):
    pass


@pytest.fixture
def no_setup(monkeypatch):
    """``run_scene`` raises: a refusal must come before the set-up."""
    def reached(*a, **k):
        raise _Reached("run_scene was reached: the input was not refused before set-up")

    monkeypatch.setattr(cli, "_runner", lambda: reached)


def _cli(argv, capsys):
    try:
        code = cli.main(argv)
    except _Reached:
        code = "reached"
    out, err = capsys.readouterr()
    return code, out, err


def _expectation(path: Path) -> str:
    first = (path / "EXPECT" if path.is_dir() else path).read_bytes().split(b"\n", 1)[0].decode()
    assert first.startswith("# ") and " | expect: " in first, f"{path.name}: first line must say what is wrong"
    return first.split(" | expect: ", 1)[1].strip()


def test_every_bad_scene_is_refused_cleanly(tmp_path, capsys, no_setup, monkeypatch):
    monkeypatch.delenv("RBC_FEM_MAX_MEMORY", raising=False)
    scenes = sorted(BAD.iterdir())
    assert len(scenes) >= 45
    failures = []
    for path in scenes:
        expect = _expectation(path)
        out = tmp_path / path.stem
        code, stdout, err = _cli(["run", str(path), "--out", str(out), "--quiet", "--steps", "1"], capsys)
        problems = []
        if code != 2:
            problems.append(f"exit status {code}")
        if expect not in err:
            problems.append(f"message lacks {expect!r}")
        if "Traceback" in err + stdout:
            problems.append("a traceback")
        if out.exists():
            problems.append("the output folder was created")
        if problems:
            failures.append(f"{path.name}: {', '.join(problems)}; stderr: {err.strip()[-300:]}")
        else:
            assert err.count("rbc-fem: ") - err.count("rbc-fem: WARNING") == 1, err  # one message
    assert not failures, "\n".join(failures)


def test_an_empty_file_and_a_missing_file(tmp_path, capsys, no_setup):
    (tmp_path / "empty.toml").write_bytes(b"")
    code, _, err = _cli(["run", str(tmp_path / "empty.toml"), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "the file is empty" in err
    code, _, err = _cli(["run", str(tmp_path / "nothere.toml"), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "'" + str(tmp_path / "nothere.toml") + "': no such file" in err
    with open(tmp_path / "huge.toml", "wb") as f:  # a data file passed by mistake (sparse: no disk used)
        f.truncate(17 * 2**20)
    code, _, err = _cli(["run", str(tmp_path / "huge.toml"), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "17.0 MiB, too large for a scene file" in err
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + GOOD.encode())  # UTF-8 with a byte-order mark: fine
    code, _, err = _cli(["run", str(tmp_path / "bom.toml"), "--out", str(tmp_path / "o")], capsys)
    assert code == "reached", err


def test_questionable_values_are_warned_and_run(tmp_path, capsys, no_setup):
    scene = tmp_path / "s.toml"
    scene.write_text(GOOD + "[fluid]\nrho = 100.0\nmu = 0.5\n[numerics]\ndiffusion_rtol = 1e-16\n"
                     "[guard]\narea_tolerance = 2.0\n")
    code, _, err = _cli(["run", str(scene), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == "reached"  # a judgement: it runs
    warned = [line for line in err.splitlines() if line.startswith("rbc-fem: WARNING: ")]
    assert len(warned) == 3 and "fluid.rho = 100.0 lies outside [500, 5000]" in warned[0]
    assert "numerics.diffusion_rtol = 1e-16 lies outside" in warned[1]
    with pytest.warns(SceneWarning, match=r"guard.area_tolerance = 2.0 lies outside \[0, 1\]"):
        validate({"domain": {"size_um": [8.0, 4.0], "h_um": 0.25}, "time": {"dt": 1e-7, "t_end": 1e-6},
                  "guard": {"area_tolerance": 2.0}})
    with pytest.warns(SceneWarning, match=r"t_stop = 0.1 > time.t_end = 1e-06: the walls never stop"):
        validate({"domain": {"size_um": [8.0, 4.0], "h_um": 0.25}, "time": {"dt": 1e-7, "t_end": 1e-6},
                  "flow": {"kind": "shear", "shear_rate": 500.0, "schedule": "go-and-stop", "t_stop": 0.1}})
    with warnings.catch_warnings():  # t_stop = t_end: a go leg that ends as the walls stop, no warning
        warnings.simplefilter("error", SceneWarning)
        validate({"domain": {"size_um": [8.0, 4.0], "h_um": 0.25}, "time": {"dt": 1e-7, "t_end": 1e-6},
                  "flow": {"kind": "shear", "shear_rate": 500.0, "schedule": "go-and-stop", "t_stop": 1e-6}})
    with pytest.warns(SceneWarning, match=r"gives 2 m/s \(the walls then move"):  # 1e5 1/s in 40 µm
        validate({"domain": {"size_um": [8.0, 40.0], "h_um": 0.25}, "time": {"dt": 1e-9, "t_end": 1e-8},
                  "flow": {"kind": "shear", "shear_rate": 1e5}})


def test_no_value_of_any_key_escapes_as_another_error():
    """Every key of every section but [cell] (and an obstacle's), each of 21 odd values: a
    SceneError or a scene whose unknowns can be counted, never a TypeError or an OverflowError."""
    import copy
    import math
    import warnings

    from rbc_fem.scene import _OBSTACLE, _SCHEMA

    base = {"domain": {"size_um": [8.0, 4.0], "h_um": 0.25}, "time": {"dt": 1e-7, "t_end": 1e-6},
            "flow": {"kind": "poiseuille", "u_max": 0.01}, "obstacles": [{"center_um": [4.0, 2.0], "radius_um": 1.0}]}
    odd = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-308, -1, 0, 1, 0.5, 10**18, "x", "auto", [1.0], [],
           [1.0, 2.0, 3.0, 4.0], {"a": 1}, True, False, [math.nan, 1.0], [True, 1.0]]
    escaped, refused = [], 0
    for section, spec in [*_SCHEMA.items(), ("obstacles", _OBSTACLE)]:
        if section == "cell":  # (the cell models' keys: rbc_fem.cells, tested there)
            continue
        for key in spec:
            for v in odd:
                doc = copy.deepcopy(base)
                table = doc if section == "" else doc["obstacles"][0] if section == "obstacles" else doc.setdefault(section, {})
                table[key] = v
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", SceneWarning)
                        estimate_memory(count_unknowns(validate(doc, "odd")))
                except SceneError:
                    refused += 1
                except Exception as e:  # noqa: BLE001
                    escaped.append(f"{section}.{key} = {v!r}: {type(e).__name__}: {e}")
    assert not escaped, "\n".join(escaped)
    assert refused > 700


def test_the_obstacle_coverage_bound_is_where_the_dlm_solve_fails():
    # measured: r = 3.9 runs (corner clearance 0.57 µm > 2h), r = 4.2 fails in the DLM KSP (0.27 µm)
    def doc(r):
        return {"domain": {"size_um": [8.0, 4.0], "h_um": 0.25}, "time": {"dt": 1e-7, "t_end": 1e-6},
                "flow": {"kind": "poiseuille", "u_max": 0.01}, "obstacles": [{"center_um": [4.0, 2.0], "radius_um": r}]}
    validate(doc(3.9))
    validate(doc(2.5))  # blocks the channel's cross-section, leaves fluid: allowed
    with pytest.raises(SceneError, match=r"obstacles\[0\].radius_um = 4.2 covers the domain"):
        validate(doc(4.2))


# ------------------------------------------------------------------------------------------------
# --out
# ------------------------------------------------------------------------------------------------

def test_out_that_is_a_file_lies_under_a_file_or_is_not_writable(tmp_path, capsys, no_setup):
    scene = tmp_path / "s.toml"
    scene.write_text(GOOD)
    (tmp_path / "afile").write_text("x")
    cases = [(tmp_path / "afile", "is a file, not a folder"),
             (tmp_path / "afile" / "sub" / "out", f"lies under {str(tmp_path / 'afile')!r}, which is a file"),
             (Path("/proc/rbc-fem-test/out"), "cannot write in '/proc'")]  # not writable, even for root
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    (tmp_path / "full-2").write_text("in the way")  # the fresh folder the run would take is a file
    cases.append((tmp_path / "full", f"{str(tmp_path / 'full-2')!r}, where this run would write, is a file"))
    cases += [(Path("."), "names no folder of its own"), (Path("/"), "names no folder of its own")]
    for out, expect in cases:
        code, stdout, err = _cli(["run", str(scene), "--out", str(out), "--quiet"], capsys)
        assert code == 2 and expect in err and "Traceback" not in err, (out, err)
    code, _, err = _cli(["run", str(scene), "--out", str(tmp_path / "new" / "deep"), "--quiet"], capsys)
    assert code == "reached" and not (tmp_path / "new").exists()  # a good folder: checked, not created early


# ------------------------------------------------------------------------------------------------
# checkpoint files
# ------------------------------------------------------------------------------------------------

class _Comm:
    """One rank (the checkpoint functions' collectives, without MPI)."""

    rank, size = 0, 1

    def bcast(self, x, root=0):
        return x

    def allgather(self, x):
        return [x]

    def gather(self, x, root=0):
        return [x]


COMM = _Comm()


def _state(seed=0, n=1000):
    rng = np.random.default_rng(seed)
    return {"t": np.array(1e-6 * seed), "n": np.array(seed), "dt": np.array(1e-7), "u": rng.random(n),
            "p": rng.random(n // 8), "X": rng.random((76, 2))}


def _same(a, b):
    return set(a) == set(b) and all(np.array_equal(a[k], b[k]) for k in a)


def test_checkpoint_round_trip_and_the_old_layout(tmp_path):
    path = tmp_path / "checkpoint.npz"
    state = _state(3)
    write_checkpoint(path, [state], json.dumps({"time": {"dt": 1e-7}}), COMM)
    meta, back = read_checkpoint(path, COMM)
    assert _same(back, state) and meta["ranks"] == 1 and meta["scene"] == {"time": {"dt": 1e-7}}
    with zipfile.ZipFile(path) as z:  # the layout: ranks, scene, r{rank}/{key}
        assert sorted(z.namelist()) == sorted(["ranks.npy", "scene.npy"] + [f"r0/{k}.npy" for k in state])
    assert not partial_path(path).exists()
    old = ROOT / "benchmarks" / "explicit_period_2d" / "checkpoint.npz"  # written by Simulation.checkpoint
    meta, s = read_checkpoint(old, COMM)
    assert meta["ranks"] == 1 and meta["scene"]["cell"]["model"] == "ring2d" and s["X"].shape == (76, 2)
    assert int(s["n"]) > 1_000_000


def test_bad_checkpoint_files_are_refused_clearly(tmp_path):
    good = tmp_path / "good.npz"
    write_checkpoint(good, [_state(1, n=20000)], "{}", COMM)
    data = good.read_bytes()
    cases = {}
    cases["missing"] = (tmp_path / "nothere.npz", "no such checkpoint file")
    (tmp_path / "adir.npz").mkdir()
    cases["directory"] = (tmp_path / "adir.npz", "a directory, not a checkpoint file")
    (tmp_path / "empty.npz").write_bytes(b"")
    cases["empty"] = (tmp_path / "empty.npz", "empty (0 bytes)")
    (tmp_path / "half.npz").write_bytes(data[: len(data) // 2])
    cases["truncated"] = (tmp_path / "half.npz", "not an .npz (zip) archive, or truncated")
    (tmp_path / "tail.npz").write_bytes(data[:-30])
    cases["truncated end"] = (tmp_path / "tail.npz", "truncated")
    bad = bytearray(data)
    i = data.index(b"r0/u.npy") + 5000  # inside u's array data
    bad[i:i + 64] = bytes(64)
    (tmp_path / "flipped.npz").write_bytes(bytes(bad))
    cases["corrupt"] = (tmp_path / "flipped.npz", "corrupt")
    np.savez(tmp_path / "foreign.npz", weights=np.ones(3))
    cases["foreign npz"] = (tmp_path / "foreign.npz", "not an rbc-fem checkpoint: an .npz without its 'ranks'")
    np.save(tmp_path / "array.npy", np.ones(3))
    cases["npy"] = (tmp_path / "array.npy", "not an .npz (zip) archive")
    (tmp_path / "text.npz").write_text("hello")
    cases["text"] = (tmp_path / "text.npz", "not an .npz (zip) archive")
    with zipfile.ZipFile(tmp_path / "zip.npz", "w") as z:
        z.writestr("readme.txt", "a zip, not numpy")
    cases["plain zip"] = (tmp_path / "zip.npz", "not an rbc-fem checkpoint")
    write_checkpoint(tmp_path / "two.npz", [_state(1), _state(2)], "{}", COMM)
    cases["ranks"] = (tmp_path / "two.npz", "written by 2 rank(s); this run has 1 (restart with mpiexec -n 2)")
    s = _state(1)
    del s["u"]
    write_checkpoint(tmp_path / "partial_state.npz", [s], "{}", COMM)
    cases["incomplete"] = (tmp_path / "partial_state.npz", "rank 0's part lacks u")
    s = _state(1)
    s["X"][3, 1] = np.nan
    write_checkpoint(tmp_path / "blown.npz", [s], "{}", COMM)
    cases["non-finite"] = (tmp_path / "blown.npz", "holds non-finite values (NaN or Inf) in X")
    for what, (path, expect) in cases.items():
        with pytest.raises(CheckpointError) as e:
            read_checkpoint(path, COMM)
        assert expect in str(e.value) and str(path) in str(e.value), (what, str(e.value))
    assert issubclass(CheckpointError, SceneError)


def test_the_cli_refuses_a_bad_restart_before_setup(tmp_path, capsys, no_setup):
    scene = tmp_path / "s.toml"
    scene.write_text(GOOD)
    (tmp_path / "empty.npz").write_bytes(b"")
    np.savez(tmp_path / "foreign.npz", weights=np.ones(3))
    (tmp_path / "adir").mkdir()
    for path, expect in ((tmp_path / "empty.npz", "empty (0 bytes)"), (tmp_path / "foreign.npz", "not an rbc-fem"),
                         (tmp_path / "adir", "a directory"), (tmp_path / "none.npz", "no such checkpoint file")):
        code, _, err = _cli(["run", str(scene), "--out", str(tmp_path / "o"), "--restart", str(path)], capsys)
        assert code == 2 and f"--restart {str(path)!r}: " in err and expect in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def _slow_save(monkeypatch, signals_during):
    """``_save`` that sends ``signals_during`` to this process half-way through writing."""
    import rbc_fem.checkpoint as ck

    real = _REAL_SAVE

    def slow(tmp, flat):
        with open(tmp, "wb") as f:
            f.write(b"PK half a file")
        for s in signals_during:
            os.kill(os.getpid(), s)
        real(tmp, flat)

    monkeypatch.setattr(ck, "_save", slow)


def test_sigterm_during_a_checkpoint_write_is_deferred_until_the_file_is_in_place(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.npz"
    write_checkpoint(path, [_state(1)], "{}", COMM)  # the previous checkpoint
    seen = []

    def handler(signum, frame):  # the run's handler (rbc_fem.interrupt.Interrupt sets a flag)
        meta, s = read_checkpoint(path, COMM)  # at delivery: the new file is complete and in place
        seen.append((signal.Signals(signum).name, int(s["n"]), partial_path(path).exists()))

    old = signal.signal(signal.SIGTERM, handler)
    try:
        _slow_save(monkeypatch, [signal.SIGTERM])
        write_checkpoint(path, [_state(2)], "{}", COMM)
        assert seen == [("SIGTERM", 2, False)]
        seen.clear()
        _slow_save(monkeypatch, [signal.SIGTERM, signal.SIGTERM])  # a second signal: deferred too
        write_checkpoint(path, [_state(3)], "{}", COMM)
        assert seen == [("SIGTERM", 3, False), ("SIGTERM", 3, False)]
    finally:
        signal.signal(signal.SIGTERM, old)
    assert _same(read_checkpoint(path, COMM)[1], _state(3)) and sorted(os.listdir(tmp_path)) == ["checkpoint.npz"]


def test_a_third_signal_abandons_the_write_and_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.npz"
    write_checkpoint(path, [_state(1)], "{}", COMM)
    _slow_save(monkeypatch, [signal.SIGINT] * 3)
    # Ctrl-C as in a terminal: a background job of a non-interactive shell (CI) starts with SIGINT
    # ignored, and an ignored signal stays ignored (rbc_fem.interrupt)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            write_checkpoint(path, [_state(2)], "{}", COMM)
    finally:
        signal.signal(signal.SIGINT, old)
    assert _same(read_checkpoint(path, COMM)[1], _state(1)) and sorted(os.listdir(tmp_path)) == ["checkpoint.npz"]


def test_sigkill_during_a_write_leaves_the_previous_checkpoint_and_the_next_write_cleans_up(tmp_path):
    script = tmp_path / "writer.py"
    script.write_text(
        "import sys, time\nfrom pathlib import Path\nimport numpy as np\nimport rbc_fem.checkpoint as ck\n"
        "sys.path.insert(0, sys.argv[2])\nfrom test_bad_input import COMM, _state\n"
        "path = Path(sys.argv[1])\nck.write_checkpoint(path, [_state(1)], '{}', COMM)\n"
        "def stuck(tmp, flat):\n    tmp.write_bytes(b'PK half a file')\n    print('writing', flush=True)\n"
        "    time.sleep(60)\nck._save = stuck\nck.write_checkpoint(path, [_state(2)], '{}', COMM)\n")
    path = tmp_path / "checkpoint.npz"
    proc = subprocess.Popen([sys.executable, str(script), str(path), str(Path(__file__).parent)],
                            stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert proc.stdout.readline().strip() == "writing"
        proc.send_signal(signal.SIGTERM)  # deferred: the writer stays in its write
        proc.kill()
        proc.wait(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert partial_path(path).exists()  # the cut write's temporary file ...
    assert _same(read_checkpoint(path, COMM)[1], _state(1))  # ... is never read: the previous one is intact
    write_checkpoint(path, [_state(3)], "{}", COMM)  # the next write takes its place
    assert _same(read_checkpoint(path, COMM)[1], _state(3)) and not partial_path(path).exists()


# ------------------------------------------------------------------------------------------------
# memory
# ------------------------------------------------------------------------------------------------

def _scene(size, h, **sections):
    doc = {"domain": {"kind": "rectangle" if len(size) == 2 else "box", "size_um": size, "h_um": h},
           "time": {"dt": 1e-7, "t_end": 1e-6}, **sections}
    return validate(doc, "m")


@pytest.mark.parametrize("size,h,step,velocity,pressure,peak", [
    # measured (docs/memory.md): summary.json's unknowns and peak_rss_mib of 3-step runs
    ([8, 4], 0.25, "lie", 1088, 144, 161.1),
    ([80, 40], 0.125, "lie", 410880, 51520, 624.6),
    ([160, 80], 0.125, "lie", 1640960, 205440, 2302.6),
    ([80, 40], 0.125, "monolithic", 410880, 51520, 1453.3),
    ([160, 80], 0.125, "monolithic", 1640960, 205440, 4150.1),
    ([8, 8, 8], 0.25, "lie", 101376, 4352, 374.4),
    ([16, 8, 8], 0.25, "lie", 202752, 8704, 597.5),
    ([8, 8, 8], 0.25, "monolithic", 101376, 4352, 530.0),
    ([80, 40], 0.25, "lie+disc", 103040, 12960, 331.0),
    ([80, 40], 0.25, "monolithic+disc", 103040, 12960, 609.2),
    ([8, 8, 8], 0.25, "lie+ball", 101376, 4352, 697.7),
    ([8, 8, 8], 0.25, "monolithic+ball", 101376, 4352, 3919.8),
])
def test_unknown_counts_and_the_memory_estimate_against_measured_runs(size, h, step, velocity, pressure, peak):
    step, _, obstacle = step.partition("+")
    obstacles = {"disc": [{"center_um": [40.0, 20.0], "radius_um": 4.0}],
                 "ball": [{"kind": "ball", "center_um": [4.0, 4.0, 4.0], "radius_um": 2.0}]}.get(obstacle, [])
    flow = {"kind": "poiseuille", "u_max": 0.001} if obstacles else {"kind": "rest"}
    c = count_unknowns(_scene(size, h, numerics={"fluid_step": step, "advection": False}, flow=flow,
                              obstacles=obstacles))
    assert (c.velocity, c.pressure, c.fluid_step) == (velocity, pressure, step)
    est = estimate_memory(c).total_mib
    assert peak <= est <= 1.6 * peak, (est, peak)  # never under, at most 60 % over


def test_unknown_counts_of_a_duct():
    from rbc_fem.scene import _SCHEMA

    if "geometry" not in _SCHEMA["domain"]:
        pytest.skip("domain.geometry (the duct) not in this version")
    c = count_unknowns(validate({"domain": {"kind": "box", "geometry": "duct", "size_um": [4.0, 4.0, 8.0], "h_um": 0.5},
                                 "time": {"dt": 1e-7, "t_end": 1e-6}, "flow": {"kind": "poiseuille", "u_max": 0.01}},
                                "d"))
    assert (c.velocity, c.pressure) == (3888, 200)  # FluidSystem's Ru, Rp of this duct: walls on x and y


def test_the_memory_refusal_and_its_override(tmp_path, capsys, no_setup, monkeypatch):
    scene = tmp_path / "s.toml"
    scene.write_text(GOOD)
    monkeypatch.delenv("RBC_FEM_MAX_MEMORY", raising=False)
    code, _, err = _cli(["run", str(scene), "--out", str(tmp_path / "o"), "--max-memory", "10M"], capsys)
    assert code == 2 and "does not fit" in err and "of 10 MiB (--max-memory = 10M)" in err and "1088 velocity" in err
    monkeypatch.setenv("RBC_FEM_MAX_MEMORY", "0.01G")
    code, _, err = _cli(["run", str(scene), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "(RBC_FEM_MAX_MEMORY = 0.01G)" in err
    for override in ("1G", "0"):  # the argument beats the variable; 0: no check
        code, out, err = _cli(["run", str(scene), "--out", str(tmp_path / "o"), "--max-memory", override], capsys)
        assert code == "reached", err
    code, _, err = _cli(["run", str(scene), "--out", str(tmp_path / "o"), "--max-memory", "lots"], capsys)
    assert code == 2 and "--max-memory = 'lots' is not accepted" in err
    assert not (tmp_path / "o").exists()


def test_sizes_and_meminfo(tmp_path):
    assert [parse_size_mib(t) for t in ("8G", "512M", "1.5GiB", "2048", "1T", "0")] == [8192, 512, 1536, 2048,
                                                                                      1024**2, 0]
    with pytest.raises(ResourceError, match="accepted: a size such as 8G"):
        parse_size_mib("-1G")
    (tmp_path / "meminfo").write_text("MemTotal:       24000000 kB\nMemAvailable:   2097152 kB\n")
    assert available_memory_mib(tmp_path / "meminfo") == 2048.0
    assert available_memory_mib(tmp_path / "none") is None
