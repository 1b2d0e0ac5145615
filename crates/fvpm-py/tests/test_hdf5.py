"""HDF5 + XDMF outputs and checkpoints, read back with independent readers (h5py, and
meshio's XDMF time-series reader), compared with the Simulation's own arrays.

scripts/test.sh installs h5py and meshio into its venv and sets FVPM_BIN to the CLI built
by cargo, so that a real multi-snapshot time series of the CLI is checked as well.
"""

from __future__ import annotations

import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fvpm

h5py = pytest.importorskip("h5py")

CASE = Path(__file__).resolve().parents[3] / "cases" / "scratch.toml"
COARSE: dict[str, Any] = {
    "specimen.finest_spacing": 80e-6,
    "specimen.total_radius": 0.5e-3,
    "specimen.refined_radius": 250e-6,
    "specimen.scratch_length": 0.6e-3,
    "indenter.slide_distance": 0.2e-3,
    "indenter.start_x": 0.15e-3,
    "indenter.depth": 30e-6,
}

UNITS = {
    "positions": "m",
    "velocities": "m/s",
    "stress": "Pa",
    "plastic_strain": "1",
    "damage": "1",
    "h": "m",
    "volume": "m^3",
    "id": "1",
    "active": "1",
}


@pytest.fixture(scope="module")
def stepped() -> fvpm.Simulation:
    sim = fvpm.Simulation.from_toml(CASE, COARSE)
    sim.step(40)
    return sim


def check_against(f: Any, sim: fvpm.Simulation) -> None:
    """The datasets of an open snapshot file equal the simulation's arrays exactly."""
    g = f["particles"]
    np.testing.assert_array_equal(g["positions"][()], sim.positions)
    np.testing.assert_array_equal(g["velocities"][()], sim.velocities)
    np.testing.assert_array_equal(g["stress"][()], sim.stress)
    np.testing.assert_array_equal(g["plastic_strain"][()], sim.plastic_strain)
    np.testing.assert_array_equal(g["damage"][()], sim.damage)
    np.testing.assert_array_equal(g["volume"][()], sim.volumes)
    np.testing.assert_array_equal(g["id"][()], sim.ids)
    np.testing.assert_array_equal(g["active"][()].astype(bool), sim.active)
    assert g["h"].shape == (sim.particle_count,) and np.all(g["h"][()] > 0.0)
    for name, units in UNITS.items():
        assert g[name].attrs["units"] == units, name
    assert g["stress"].attrs["components"] == "xx yy zz xy yz zx"
    assert f.attrs["time"] == sim.time
    assert f.attrs["step"] == sim.steps
    assert f.attrs["case"] == sim.case_text
    ind = f["indenter"]
    np.testing.assert_array_equal(ind["centre"][()][0], sim.indenter.position)
    np.testing.assert_array_equal(ind["velocity"][()][0], sim.indenter.velocity)
    np.testing.assert_array_equal(ind["force"][()][0], sim.indenter.force)
    np.testing.assert_array_equal(ind["load"][()][0], sim.indenter.load)
    assert ind["radius"][0] == sim.indenter.radius
    assert ind["force"].attrs["units"] == "N"


def test_save_snapshot_reads_back_in_h5py(stepped: fvpm.Simulation, tmp_path: Path) -> None:
    path = tmp_path / "state.h5"
    stepped.save_snapshot(path)
    assert not (tmp_path / "state.h5.tmp").exists()
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "fvpm snapshot"
        check_against(f, stepped)


def test_unwritable_paths_are_os_errors(stepped: fvpm.Simulation, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OSError):
        stepped.save_snapshot(blocker / "state.h5")
    with pytest.raises(OSError):
        stepped.save_checkpoint(tmp_path / "missing" / "ck.h5")
    assert not list(tmp_path.glob("**/*.h5"))


def test_save_writes_a_series_meshio_and_h5py_agree_on(
    stepped: fvpm.Simulation, tmp_path: Path
) -> None:
    stepped.save(tmp_path)
    xdmf = tmp_path / "particles.xdmf"
    root = ET.parse(xdmf).getroot()
    grids = root.find("Domain").findall("Grid")  # type: ignore[union-attr]
    assert [g.get("Name") for g in grids] == ["indenter", "particles"]
    assert all(g.get("CollectionType") == "Temporal" for g in grids)
    with h5py.File(tmp_path / "particles_0000.h5", "r") as f:
        check_against(f, stepped)
    meshio = pytest.importorskip("meshio")
    with meshio.xdmf.TimeSeriesReader(xdmf) as reader:
        points, cells = reader.read_points_cells()
        assert reader.num_steps == 1
        t, point_data, _ = reader.read_data(0)
    assert t == stepped.time
    np.testing.assert_array_equal(points, stepped.positions)
    assert cells[0].type == "vertex" and len(cells[0].data) == stepped.particle_count
    np.testing.assert_array_equal(point_data["velocities"], stepped.velocities)
    np.testing.assert_array_equal(point_data["stress"], stepped.stress)
    np.testing.assert_array_equal(point_data["plastic_strain"], stepped.plastic_strain)
    np.testing.assert_array_equal(point_data["damage"], stepped.damage)
    np.testing.assert_array_equal(point_data["volume"], stepped.volumes)
    np.testing.assert_array_equal(point_data["active"].astype(bool), stepped.active)


def test_checkpoint_continues_bit_for_bit(tmp_path: Path) -> None:
    a = fvpm.Simulation.from_toml(CASE, COARSE)
    a.step(37)
    path = tmp_path / "ck.h5"
    a.save_checkpoint(path)
    b = fvpm.Simulation.from_checkpoint(path)
    assert b.steps == 37 and b.time == a.time and b.dt == a.dt
    assert b.case_text == a.case_text
    np.testing.assert_array_equal(b.forces(), a.forces())
    a.step(50)
    b.step(50)
    for name in ("positions", "velocities", "stress", "plastic_strain", "damage", "volumes"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    np.testing.assert_array_equal(b.forces(), a.forces())
    assert a.energies() == b.energies()
    assert a.indenter.force == b.indenter.force


def test_bad_checkpoints_raise(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        fvpm.Simulation.from_checkpoint(tmp_path / "missing.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    with pytest.raises(fvpm.FvpmInputError):
        fvpm.Simulation.from_checkpoint(junk)
    sim = fvpm.Simulation.from_toml(CASE, COARSE)
    snap = tmp_path / "snap.h5"
    sim.save_snapshot(snap)
    with pytest.raises(fvpm.FvpmInputError, match="not an fvpm checkpoint"):
        fvpm.Simulation.from_checkpoint(snap)


@pytest.mark.skipif("FVPM_BIN" not in os.environ, reason="FVPM_BIN (the CLI) not given")
def test_cli_time_series_in_meshio_and_h5py(tmp_path: Path) -> None:
    """A CLI run with 5 snapshots: every XDMF time names the matching HDF5 file, meshio
    reads each step's fields, and the last snapshot equals the Python run of the case."""
    out = tmp_path / "cli"
    sets = [f"{k}={v!r}" for k, v in COARSE.items()] + ["output.snapshot_interval=5e-7"]
    args = [os.environ["FVPM_BIN"], "run", str(CASE), "--out", str(out), "--quiet"]
    for s in sets:
        args += ["--set", s]
    subprocess.run(args, check=True, timeout=300)
    files = sorted(out.glob("particles_*.h5"))
    assert len(files) >= 5
    meshio = pytest.importorskip("meshio")
    with meshio.xdmf.TimeSeriesReader(out / "particles.xdmf") as reader:
        points, _ = reader.read_points_cells()
        assert reader.num_steps == len(files)
        times = []
        for k in range(reader.num_steps):
            t, pd, _ = reader.read_data(k)
            times.append(t)
            with h5py.File(files[k], "r") as f:
                assert f.attrs["time"] == t
                np.testing.assert_array_equal(pd["velocities"], f["particles/velocities"][()])
                np.testing.assert_array_equal(pd["stress"], f["particles/stress"][()])
    assert times == sorted(times) and times[0] == 0.0
    # the same case stepped from Python ends in the same state as the CLI's last snapshot
    sim = fvpm.Simulation.from_toml(CASE, {**COARSE, "output.snapshot_interval": 5e-7})
    sim.run()
    with h5py.File(files[-1], "r") as f:
        check_against(f, sim)
    with h5py.File(files[0], "r") as f:
        np.testing.assert_array_equal(points, f["particles/positions"][()])
