"""XDMF output (checked with h5py and the XML), scene validation and the CLI."""

import json
import os
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from rbc_fem.domain import rectangle
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.io.xdmf import FluidWriter
from rbc_fem.params import FluidParameters
from rbc_fem.scene import SceneError, load_scene, validate

from conftest import ROOT, mpiexec, run_script


def test_xdmf_time_series(tmp_path):
    dom = rectangle(4, 2, 0.25)
    flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))], body_forces=[BodyForce((1e5, 0))])
    s = FluidSystem(dom, FluidParameters(), flow)
    ls = LieSplitting(s, 1e-7)
    with FluidWriter(s, tmp_path / "out") as w:
        for _ in range(3):
            ls.step()
            w.write(ls.t, ls.u, ls.p)
    for name, ncomp, nnodes in (("velocity", 2, 17 * 9), ("pressure", 1, 9 * 5)):
        root = ET.parse(tmp_path / "out" / f"{name}.xdmf").getroot()
        grids = root.findall(".//Grid[@GridType='Collection']/Grid")
        times = [float(g.find("Time").get("Value")) for g in grids]
        assert np.allclose(times, [1e-7, 2e-7, 3e-7])
        with h5py.File(tmp_path / "out" / f"{name}.h5") as h5:
            geom = h5["Mesh/mesh/geometry"][:]
            assert geom.shape[0] == nnodes
            steps = sorted(h5[f"Function/{name}"].keys(), key=float)
            assert len(steps) == 3
            last = h5[f"Function/{name}/{steps[-1]}"][:]
            assert last.shape[0] == nnodes and last.shape[1] >= ncomp
            assert np.all(np.isfinite(last)) and np.abs(last).max() > 0
    # the stored velocity is the computed one: max u_x matches
    with h5py.File(tmp_path / "out" / "velocity.h5") as h5:
        ux = h5[f"Function/velocity/{sorted(h5['Function/velocity'].keys(), key=float)[-1]}"][:, 0]
    assert np.isclose(ux.max(), ls.u.getArray()[0::2].max(), rtol=1e-12)


@pytest.mark.parametrize("doc,match", [
    ({"domain": {"size_um": [4, 2], "h_um": 0.25, "kind": "rectangl"}, "time": {"dt": 1e-7, "t_end": 1e-6}},
     r"domain.kind = 'rectangl' is not accepted; accepted: 'rectangle' or 'box'"),
    ({"domain": {"size_um": [4, 2], "hh_um": 0.25}, "time": {"dt": 1e-7, "t_end": 1e-6}},
     r"unknown key 'domain.hh_um' \(did you mean 'h_um'\?\)"),
    ({"domain": {"size_um": [4, 2], "h_um": -1}, "time": {"dt": 1e-7, "t_end": 1e-6}},
     r"domain.h_um = -1 is not accepted; accepted: a positive mesh size"),
    ({"domain": {"size_um": [4, 2], "h_um": 0.25}, "time": {"dt": "1e-7", "t_end": 1e-6}},
     r"time.dt = '1e-7' is not accepted; accepted: a positive time step in s or 'auto'"),
    ({"domain": {"size_um": [4, 2], "h_um": 0.25}, "time": {"t_end": 1e-6}}, r"time.dt is required"),
    ({"domain": {"size_um": [4, 2], "h_um": 0.25}, "flow": {"kind": "shear"}, "time": {"dt": 1e-7, "t_end": 1e-6}},
     r"needs exactly one of flow.shear_rate, flow.wall_speed, flow.capillary_number"),
    ({"domian": {}}, r"unknown section \[domian\] \(did you mean 'domain'\?\)"),
    ({"domain": {"size_um": [4, 2], "h_um": 0.3}, "time": {"dt": 1e-7, "t_end": 1e-6}},
     r"domain.size_um = \[4, 2\] with domain.h_um = 0.3: length along x = 4 µm is not a whole number"),
    ({"domain": {"size_um": [4, 2], "h_um": 0.25}, "time": {"dt": 1e-7, "t_end": 1e-6},
      "obstacle": [{"center_um": [1.0, 1.0], "radius_um": 0.5}]},
     r"unknown section \[\[obstacle\]\] \(did you mean 'obstacles'\?\)"),
    ({"domain": {"size_um": [4, 2], "h_um": 0.25}, "time": {"dt": 1e-7, "t_end": 1e-6},
      "obstacles": {"center_um": [1.0, 1.0], "radius_um": 0.5}},
     r"obstacles must be an array of tables \[\[obstacles\]\]"),
    ({"descripton": "x", "domain": {"size_um": [4, 2], "h_um": 0.25}, "time": {"dt": 1e-7, "t_end": 1e-6}},
     r"unknown key 'descripton' \(did you mean 'description'\?\)"),
    ({"tags": [1, 2], "domain": {"size_um": [4, 2], "h_um": 0.25}, "time": {"dt": 1e-7, "t_end": 1e-6}},
     r"unknown key 'tags'; accepted in \[top level\]"),
])
def test_bad_scenes_are_rejected_clearly(doc, match):
    with pytest.raises(SceneError, match=match):
        validate(doc, "bad")


def test_bundled_scenes_validate():
    for name in ("poiseuille_startup_2d", "shear_2d"):
        assert load_scene(name).values["time"]["dt"] > 0
    with pytest.raises(SceneError, match="not a bundled scene"):
        load_scene("poiseuile_startup_2d")


def test_cli_runs_default_scene_and_never_overwrites(tmp_path):
    code = "import sys\nfrom rbc_fem.cli import main\nraise SystemExit(main(sys.argv[1:]))\n"
    run_script(code, tmp_path, args=("run", "--steps", "20", "--out", "res", "--quiet"))
    run_script(code, tmp_path, args=("run", "--steps", "20", "--out", "res", "--quiet"))
    first = json.loads((tmp_path / "res" / "summary.json").read_text())
    second = json.loads((tmp_path / "res-2" / "summary.json").read_text())
    assert first["steps"] == second["steps"] == 20
    assert 50 < first["peak_rss_mib"] < 8192  # DOLFINx and PETSc alone take ~150 MiB
    assert first["divergence"] < 1e-8  # of u^{n+1}: the diffusion step leaves an O(dt) divergence
    # the main job is a cell: its membrane frames and the shapes picture (no fluid fields)
    assert first["scene"] == "cell_tumbling_2d_short" and first["cell"]["coupling"] == "SemiImplicitIB"
    assert (tmp_path / "res" / "membrane.h5").exists() and (tmp_path / "res" / "shapes.png").exists()
    assert not (tmp_path / "res" / "velocity.h5").exists()


def test_cli_bad_scene_writes_nothing(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "bad.toml"
    bad.write_text('[domain]\nsize_um = [4, 2]\nh_um = 0.25\n[time]\ndt = 1e-7\nt_end = 1e-6\n[flow]\nkind = "sheer"\n')
    res = subprocess.run([sys.executable, "-m", "rbc_fem.cli", "run", str(bad), "--out", "o"], cwd=tmp_path,
                         capture_output=True, text=True, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert res.returncode == 2
    assert "flow.kind = 'sheer' is not accepted" in res.stderr
    assert not (tmp_path / "o").exists()


def test_membrane_xdmf_moving_mesh(tmp_path):
    from rbc_fem.io.membrane_xdmf import MembraneWriter, read_membrane

    th = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    w = MembraneWriter(tmp_path / "m.xdmf", MembraneWriter.ring_cells(12))
    footer = "</Grid></Domain></Xdmf>\n"
    before = ""
    for k in range(3):
        X = np.stack([np.cos(th) * (1 + k), np.sin(th)], axis=1)
        w.write(0.1 * k, X, force=X * 2)
        text = (tmp_path / "m.xdmf").read_text()
        ET.fromstring(text)  # valid after every write
        assert text.endswith(footer) and text.startswith(before[: -len(footer)])  # earlier frames untouched
        before = text
    root = ET.parse(tmp_path / "m.xdmf").getroot()
    grids = root.findall(".//Grid[@CollectionType='Temporal']/Grid")
    assert [float(g.find("Time").get("Value")) for g in grids] == [0.0, 0.1, 0.2]
    assert grids[0].find("Topology").get("TopologyType") == "Polyline"
    with h5py.File(tmp_path / "m.h5") as h5:
        assert np.allclose(h5["X/2"][:, 0], 3 * np.cos(th))
        assert np.allclose(h5["force/1"][:], 2 * h5["X/1"][:])
        assert h5["cells"][:].tolist()[-1] == [11, 0]
    # read back: times from the XDMF file, arrays from the HDF5 file, frame by frame
    m = read_membrane(tmp_path / "m.xdmf", names=("force",))
    assert m.t.tolist() == [0.0, 0.1, 0.2] and m.X.shape == (3, 12, 2)
    assert np.array_equal(m.X[1, :, 0], 2 * np.cos(th)) and np.array_equal(m.data["force"], 2 * m.X)
    with pytest.raises(KeyError, match=r"no point data \['velocity'\]; it holds \['force'\]"):
        read_membrane(tmp_path / "m.h5", names=("velocity",))
    with pytest.raises(FileNotFoundError, match="nothere.xdmf: no such file"):
        read_membrane(tmp_path / "nothere.xdmf")


def test_cell_scene_runs_with_either_coupling(tmp_path):
    import tomllib

    from rbc_fem.io.membrane_xdmf import read_membrane
    from rbc_fem.scene import bundled_scenes
    from rbc_fem.run import run_scene

    raw = tomllib.loads(bundled_scenes()["cell_tumbling_2d"].read_text())
    raw["domain"].update(size_um=[16.0, 12.0], h_um=0.5)
    raw["cell"]["center_um"] = [8.0, 6.0]
    for coupling, dt, xdmf in (("explicit", 2e-8, True), ("semi-implicit", 1e-5, "membrane")):
        raw["cell"]["coupling"] = coupling
        raw["time"]["dt"] = dt
        raw["output"].update(xdmf=xdmf, every=5)
        s = run_scene(validate(raw, "cell"), tmp_path / coupling, steps=10, progress=False)
        assert s["cell"]["max_area_error"] < 1e-3, (coupling, s["cell"])
        # output.xdmf = "membrane": the membrane's frames only, no fluid fields
        assert (tmp_path / coupling / "velocity.xdmf").exists() == (xdmf is True)
        m = read_membrane(tmp_path / coupling / "membrane.xdmf")
        assert np.allclose(m.t, [0.0, 5 * dt, 10 * dt], rtol=1e-12, atol=0)
        assert (tmp_path / coupling / "diagnostics.csv").read_text().startswith("step,t_s,kinetic_energy")
    raw["cell"]["coupling"] = "implicit"
    with pytest.raises(SceneError, match=r"cell.coupling = 'implicit' is not accepted; accepted: 'explicit'"):
        validate(raw, "cell")


# SIGINT takes the same path as SIGTERM (one flag; test_bad_input checks both signals' deferral): heavy tier;
# so does the 2-rank run (the 2-rank restart stays in the default run: test_run.py)
@pytest.mark.parametrize("sig,ranks", [("SIGTERM", 1), pytest.param("SIGINT", 1, marks=pytest.mark.heavy),
                                       pytest.param("SIGTERM", 2, marks=[pytest.mark.mpi, pytest.mark.heavy])])
def test_a_signal_stops_the_run_with_a_checkpoint_that_restarts_bit_for_bit(tmp_path, sig, ranks):
    """SIGTERM (a batch system's time limit) or SIGINT (Ctrl-C) during the time loop: the run
    finishes its step, writes checkpoint, diagnostics and summary ("interrupted by …") and exits
    with 128 + the signal number; ``--restart`` from that checkpoint ends on exactly the state of a
    run that was never interrupted (bit for bit; on 2 ranks to parallel MUMPS's run-to-run
    round-off). Under mpiexec (which forwards the signal) the ranks stop together at a multiple of
    50 steps."""
    import signal
    import subprocess
    import sys
    import time

    scene = tmp_path / "long.toml"
    scene.write_text((ROOT / "rbc_fem" / "scenes" / "poiseuille_startup_2d.toml").read_text()
                     .replace("h_um = 0.25", "h_um = 0.5").replace("t_end = 1e-4", "t_end = 4e-4")
                     .replace("xdmf = true", "xdmf = false"))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cli = [sys.executable, "-m", "rbc_fem.cli", "run", str(scene), "--quiet"]
    if ranks > 1:
        cli = [mpiexec(), "-n", str(ranks), *cli]
    # the child starts with SIGINT at its default even where this process ignores it (a background
    # job of a non-interactive shell): an ignored signal stays ignored by design
    proc = subprocess.Popen(cli + ["--out", "cut"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    diag = tmp_path / "cut" / "diagnostics.csv"
    t0 = time.monotonic()
    while not (diag.exists() and len(diag.read_text().splitlines()) >= 4):  # a few records in
        assert proc.poll() is None and time.monotonic() - t0 < 120, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + getattr(signal, sig), err
    assert f"interrupted by {sig}" in err and "--restart" in err
    summary = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert summary["status"] == f"interrupted by {sig}" and 0 < summary["steps"] < 4000
    with np.load(tmp_path / "cut" / "checkpoint.npz") as z:
        assert int(z["r0/n"]) == summary["steps"] and int(z["ranks"]) == ranks
    assert ranks == 1 or summary["steps"] % 50 == 0
    rows = diag.read_text().splitlines()
    assert rows[-1].split(",")[0] == str(summary["steps"])  # the last record is the stopped step
    subprocess.run(cli + ["--out", "rest", "--restart", "cut/checkpoint.npz"], cwd=tmp_path, env=env, check=True)
    subprocess.run(cli + ["--out", "straight"], cwd=tmp_path, env=env, check=True)
    with np.load(tmp_path / "rest" / "checkpoint.npz") as a, np.load(tmp_path / "straight" / "checkpoint.npz") as b:
        assert int(a["r0/n"]) == int(b["r0/n"]) == 4000
        for k in (f"r{r}/{v}" for r in range(ranks) for v in ("u", "p")):
            if ranks == 1:
                assert np.array_equal(a[k], b[k]), k
            else:  # parallel MUMPS (the projection) is not reproducible from run to run: round-off,
                # against the flow's scales (u_max; for p, which is round-off itself here, G W = 24 Pa)
                scale = 0.025 if k.endswith("/u") else 24.0
                assert np.abs(a[k] - b[k]).max() <= 1e-10 * scale, k


@pytest.mark.parametrize("steps", ["0", "-5", "ten"])
def test_cli_refuses_a_step_count_below_one(steps, capsys):
    from rbc_fem.cli import main

    with pytest.raises(SystemExit) as e:
        main(["run", "--steps", steps])
    assert e.value.code == 2
    assert f"argument --steps: '{steps}'; accepted: a whole number of steps >= 1" in capsys.readouterr().err


def test_a_swinging_motion_goes_into_the_summary_as_json():
    """The motion of summary.json: nested dataclasses (the swing extrema), arrays and tuples as
    lists, nan as null (a swinging result once broke the summary's JSON encoding)."""
    import json

    from rbc_fem.analysis import classify_motion
    from rbc_fem.summary import jsonable as _jsonable

    T = 0.04
    t = np.linspace(0.0, 5.25 * T, 2626)
    theta = np.radians(10.0) + np.radians(15.0) * np.sin(2 * np.pi * t / T)
    phi = np.mod(np.pi * t / T - np.pi / 3 + np.pi / 2, np.pi) - np.pi / 2
    m = classify_motion(t, theta, phi)
    assert m.kind == "swinging" and m.swing.rise.size > 0
    back = json.loads(json.dumps(_jsonable(m), allow_nan=False))
    assert back["swing"]["rise"] == pytest.approx(m.swing.rise.tolist())
    assert back["tb_per_cycle"] is None and back["tb_runs"] == [] and back["kind"] == "swinging"
