"""Tests of fvpm.Simulation: the scratch run of fvpm-core driven from Python.

Every simulation here is a coarse version of cases/scratch.toml (about 1200 particles,
~15 ms per step in the dev build), so the whole file runs in well under a minute; only
one fixture runs a case to its end (~340 steps, with faster descent and slide).
"""

from __future__ import annotations

import _thread
import csv
import json
import math
import re
import signal
import threading
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fvpm

CASE = Path(__file__).resolve().parents[3] / "cases" / "scratch.toml"

COARSE: dict[str, Any] = {
    "specimen.finest_spacing": 80e-6,
    "specimen.total_radius": 0.6e-3,
    "specimen.refined_radius": 250e-6,
    "specimen.scratch_length": 0.6e-3,
    "indenter.slide_distance": 0.2e-3,
    "indenter.start_x": 0.1e-3,
    "indenter.depth": 30e-6,
}
# the same specimen, indenter three times faster: a complete run in ~340 steps
FAST = {**COARSE, "indenter.descent_speed": 300.0, "indenter.slide_speed": 300.0}

SUMMARY_KEYS = {
    "particles",
    "steps",
    "wall_seconds",
    "threads",
    "normal_load_mean_N",
    "normal_load_std_N",
    "tangential_force_mean_N",
    "tangential_force_std_N",
    "lateral_force_mean_N",
    "deleted_particles",
    "energy_balance_error",
    "groove_depth_m",
    "groove_width_m",
    "pileup_height_m",
}

ENERGY_KEYS = {
    "kinetic",
    "bodies_kinetic",
    "elastic",
    "plastic_work",
    "dissipated",
    "external_work",
    "removed",
    "initial",
    "scale",
    "balance",
    "relative_error",
}


def coarse(**extra: Any) -> fvpm.Simulation:
    return fvpm.Simulation.from_toml(CASE, {**COARSE, **extra})


@pytest.fixture(scope="module")
def finished() -> fvpm.Simulation:
    """A coarse, fast case run to its end time."""
    sim = fvpm.Simulation.from_toml(str(CASE), FAST)
    sim.run()
    return sim


# ---------------------------------------------------------------------------------------
# building
# ---------------------------------------------------------------------------------------


def test_exception_classes() -> None:
    assert issubclass(fvpm.FvpmInstabilityError, fvpm.FvpmError)
    assert not issubclass(fvpm.FvpmInstabilityError, ValueError)
    assert fvpm.FvpmInstabilityError.__module__ == "fvpm"
    assert fvpm.Simulation.__module__ == "fvpm"


def test_from_toml_with_overrides() -> None:
    sim = coarse()
    assert 500 < sim.particle_count < 5000
    assert sim.time == 0.0 and sim.steps == 0 and not sim.finished
    assert sim.dt > 0.0
    # end = depth / descent_speed + slide_distance / slide_speed (no gap, no dwell)
    assert sim.end_time == pytest.approx(30e-6 / 100.0 + 0.2e-3 / 100.0, rel=1e-12)
    case = tomllib.loads(sim.case_text)
    assert case["specimen"]["finest_spacing"] == 80e-6
    assert case["indenter"]["depth"] == 30e-6
    assert case["material"]["elastic"]["density"] == 8960.0  # from the file
    assert repr(sim).startswith("Simulation(case=")
    assert sim.wall_seconds > 0.0


def test_from_dict_matches_file() -> None:
    """Simulation(dict) builds the same scene as from_toml with the same values."""
    with CASE.open("rb") as f:
        case = tomllib.load(f)
    for key, value in COARSE.items():
        section, name = key.split(".")
        case[section][name] = value
    from_dict = fvpm.Simulation(case)
    from_file = coarse()
    assert from_dict.particle_count == from_file.particle_count
    assert from_dict.dt == from_file.dt
    assert from_dict.end_time == from_file.end_time
    np.testing.assert_array_equal(from_dict.positions, from_file.positions)
    np.testing.assert_array_equal(from_dict.volumes, from_file.volumes)
    assert "<dict>" in repr(from_dict)


def test_dict_with_overrides_and_defaults() -> None:
    """Keys left out take the defaults; overrides apply to a dict case too."""
    sim = fvpm.Simulation(
        {"specimen": {"finest_spacing": 80e-6, "total_radius": 0.6e-3}},
        {"specimen.scratch_length": 0.6e-3, "indenter.slide_distance": 0.2e-3},
    )
    case = tomllib.loads(sim.case_text)
    assert case["specimen"]["scratch_length"] == 0.6e-3
    assert case["indenter"]["slide_distance"] == 0.2e-3
    assert sim.end_time == pytest.approx(60e-6 / 100.0 + 0.2e-3 / 100.0, rel=1e-12)


def test_override_value_types() -> None:
    """bool -> true/false, int, float (also numpy scalars), str quoted, lists inline."""
    sim = coarse(
        title='a "quoted" title\nover two lines',
        **{
            "specimen.half": False,
            "specimen.fixed_hulls": np.int64(1),
            "indenter.damping": np.float64(0.125),
            "solver.gravity": [0.0, 0.0, -9.81],
            "output.force_interval": 1e-8,
        },
    )
    case = tomllib.loads(sim.case_text)
    assert case["title"] == 'a "quoted" title\nover two lines'
    assert case["specimen"]["half"] is False
    assert case["specimen"]["fixed_hulls"] == 1
    assert case["indenter"]["damping"] == 0.125
    assert case["solver"]["gravity"] == [0.0, 0.0, -9.81]
    assert case["output"]["force_interval"] == 1e-8


def test_unknown_key_names_the_key() -> None:
    with pytest.raises(ValueError, match="bogus") as info:
        coarse(**{"specimen.bogus": 1.0})
    assert isinstance(info.value, fvpm.FvpmInputError)
    assert "scratch.toml" in str(info.value)
    with pytest.raises(fvpm.FvpmInputError, match=r"(?s)<dict>.*dept"):
        fvpm.Simulation({"indenter": {"dept": 30e-6}})


def test_impossible_value_names_the_key() -> None:
    with pytest.raises(ValueError, match=r"`indenter\.depth`.*smaller than the indenter radius"):
        coarse(**{"indenter.depth": 200e-6})
    with pytest.raises(fvpm.FvpmInputError, match=r"indenter\.depth"):
        fvpm.Simulation({"indenter": {"depth": 1.0}})


def test_wrong_type_is_a_value_error() -> None:
    with pytest.raises(fvpm.FvpmInputError, match="depth"):
        coarse(**{"indenter.depth": "deep"})


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"indenter.depth": None}, "TOML has no null"),
        ({1: 2.0}, "keys must be str"),
        ([("indenter.depth", 1e-5)], "overrides must be a dict"),
        ({"indenter.depth": object()}, "cannot express"),
    ],
    ids=["None", "int key", "list", "object"],
)
def test_bad_overrides(overrides: Any, message: str) -> None:
    with pytest.raises(fvpm.FvpmInputError, match=message):
        fvpm.Simulation.from_toml(CASE, overrides)


def test_bad_case_dict() -> None:
    with pytest.raises(fvpm.FvpmInputError, match="case must be a dict"):
        fvpm.Simulation(5)  # type: ignore[arg-type]
    with pytest.raises(fvpm.FvpmInputError, match="TOML has no null"):
        fvpm.Simulation({"solver": {"dt": None}})


def test_missing_file_is_an_os_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        fvpm.Simulation.from_toml(tmp_path / "nowhere.toml")


# ---------------------------------------------------------------------------------------
# stepping
# ---------------------------------------------------------------------------------------


def test_step_advances_time_by_dt() -> None:
    sim = coarse()
    t = 0.0
    for k in range(1, 4):
        dt = sim.dt
        sim.step()
        t += dt
        assert sim.steps == k
        assert sim.time == pytest.approx(t, rel=1e-14)
    dt = sim.dt
    sim.step(2)
    assert sim.steps == 5
    assert sim.time > t + dt
    sim.step(0)
    assert sim.steps == 5
    with pytest.raises(ValueError, match="n = -1"):
        sim.step(-1)


def test_run_until_stops_there() -> None:
    sim = coarse()
    until = 10.5 * sim.dt
    taken = sim.run(until=until)
    assert taken == sim.steps >= 10
    assert sim.time == pytest.approx(until, rel=1e-12)
    assert sim.run(until=until) == 0
    assert sim.run(until=0.5 * until) == 0
    assert sim.time == pytest.approx(until, rel=1e-12)
    # dt is the solver's again after the shortened step
    assert sim.dt > 0.4 * until / 10.5
    with pytest.raises(ValueError, match="must be finite"):
        sim.run(until=math.nan)


def test_run_defaults_to_end_time(finished: fvpm.Simulation) -> None:
    assert finished.finished
    assert finished.time == pytest.approx(finished.end_time, rel=1e-12)
    steps = finished.steps
    assert finished.run() == 0
    assert finished.steps == steps


def test_arrays_shapes_dtypes_read_only() -> None:
    sim = coarse()
    n = sim.particle_count
    expected = {
        "positions": ((n, 3), np.float64),
        "velocities": ((n, 3), np.float64),
        "stress": ((n, 6), np.float64),
        "plastic_strain": ((n,), np.float64),
        "damage": ((n,), np.float64),
        "volumes": ((n,), np.float64),
        "active": ((n,), np.bool_),
        "ids": ((n,), np.uint64),
    }
    for name, (shape, dtype) in expected.items():
        arr = getattr(sim, name)
        assert isinstance(arr, np.ndarray), name
        assert arr.shape == shape, name
        assert arr.dtype == dtype, name
        assert not arr.flags.writeable, name
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = arr[0]
    assert np.all(sim.active)
    assert len(np.unique(sim.ids)) == n
    assert np.all(sim.volumes > 0.0)
    assert np.all(sim.stress == 0.0)  # the specimen starts unstressed
    assert np.all(np.isfinite(sim.positions))


def test_arrays_are_views_refreshed_by_step() -> None:
    """A property is a read-only view of the Simulation's buffer: reading copies nothing,
    all reads share one buffer, and step/run refresh it in place."""
    sim = coarse()
    x0 = sim.positions
    v0 = sim.velocities
    kept = x0.copy()
    assert x0.base is sim or x0.base.base is sim  # the view keeps the simulation alive
    assert np.shares_memory(x0, sim.positions)
    assert np.all(v0 == 0.0)
    # the sphere reaches the first particles' surface points within a few steps (no particle
    # sits exactly under its centre)
    sim.step(40)
    assert np.any(v0 != 0.0)  # refreshed in place
    assert np.any(x0 != kept)
    np.testing.assert_array_equal(x0, sim.positions)
    for name in ("stress", "plastic_strain", "damage", "volumes", "active", "ids"):
        a = getattr(sim, name)
        assert np.shares_memory(a, getattr(sim, name)), name
    assert not x0.flags.writeable
    with pytest.raises(ValueError):
        x0.flags.writeable = True


def test_a_view_outlives_its_name() -> None:
    import gc

    sim = coarse()
    sim.step(3)
    x = sim.positions
    kept = x.copy()
    del sim
    gc.collect()
    np.testing.assert_array_equal(x, kept)  # the buffer lives as long as a view does


def test_stress_is_cauchy(finished: fvpm.Simulation) -> None:
    sigma = finished.stress
    assert np.all(np.isfinite(sigma))
    assert np.any(sigma != 0.0)
    # compression under the indenter: the mean stress is negative somewhere
    assert np.min(sigma[:, :3].mean(axis=1)) < 0.0
    assert np.max(finished.plastic_strain) > 0.0
    assert np.all(finished.damage >= 0.0)


def test_nothing_moves_before_contact() -> None:
    """With a gap above the surface, the first steps leave the specimen exactly at rest."""
    sim = coarse(**{"indenter.initial_gap": 5e-6})
    x0 = sim.positions
    z0 = sim.indenter.position[2]
    sim.step(5)
    assert 100.0 * sim.time < 5e-6  # still above the surface
    assert np.all(sim.velocities == 0.0)
    np.testing.assert_array_equal(sim.positions, x0)
    assert np.all(sim.stress == 0.0)
    ind = sim.indenter
    assert ind.force == (0.0, 0.0, 0.0)
    assert ind.load == (0.0, 0.0, 0.0)
    assert ind.motion == "path"
    assert ind.radius == pytest.approx(200e-6)
    assert ind.position[2] == pytest.approx(z0 - 100.0 * sim.time, rel=1e-12)
    assert ind.velocity == pytest.approx((0.0, 0.0, -100.0), rel=1e-9)
    assert sim.energies()["kinetic"] == 0.0


def test_energies(finished: fvpm.Simulation) -> None:
    e = finished.energies()
    assert set(e) == ENERGY_KEYS
    assert all(isinstance(v, float) for v in e.values())
    balance = (
        e["kinetic"]
        + e["bodies_kinetic"]
        + e["elastic"]
        + e["plastic_work"]
        + e["dissipated"]
        + e["removed"]
        - e["external_work"]
        - e["initial"]
    )
    assert e["balance"] == pytest.approx(balance, rel=1e-9, abs=1e-12 * e["scale"])
    assert e["external_work"] > 0.0 and e["plastic_work"] > 0.0
    assert 0.0 <= e["relative_error"] < 0.25


def test_forces_and_loads(finished: fvpm.Simulation) -> None:
    f = finished.forces()
    assert f.dtype == np.float64 and f.ndim == 2 and f.shape[1] == 7
    assert f.shape[0] > 10
    t = f[:, 0]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0.0)
    assert t[-1] == pytest.approx(finished.end_time, rel=1e-12)
    # the centre slides from start_x to start_x + slide_distance
    assert f[0, 1] == pytest.approx(0.1e-3) and f[-1, 1] == pytest.approx(0.3e-3)
    # the last row is the final state
    ind = finished.indenter
    np.testing.assert_allclose(f[-1, 1:4], ind.position, rtol=1e-12)
    np.testing.assert_allclose(f[-1, 4:7], ind.load, rtol=1e-12)
    fx, fy, fz = ind.force
    assert ind.load == (fz, -fx, fy)
    sliding = f[t > 0.5 * finished.end_time]
    # the penalty contact only pushes (L >= 0); on this coarse, fast (300 m/s) case the
    # sphere may lose contact for an instant, but it carries load on average
    assert np.all(sliding[:, 4] >= 0.0), "the specimen never pulls the indenter down"
    assert sliding[:, 4].mean() > 0.0, "the specimen pushes the indenter up while it slides"
    assert np.mean(sliding[:, 5]) > 0.0, "and resists the slide"


# ---------------------------------------------------------------------------------------
# the indenter from Python
# ---------------------------------------------------------------------------------------


def test_set_indenter_manual_motion() -> None:
    sim = coarse(**{"indenter.initial_gap": 5e-6})
    start = np.array([0.15e-3, 0.0, 0.4e-3])
    v = np.array([3.0, -1.0, 2.0])
    sim.set_indenter(position=start, velocity=v)
    ind = sim.indenter
    assert ind.motion == "manual"
    assert ind.position == tuple(start)
    assert ind.velocity == tuple(v)
    expected = start.copy()
    for _ in range(3):
        dt = sim.dt
        sim.step()
        expected += v * dt
        np.testing.assert_allclose(sim.indenter.position, expected, rtol=1e-12)
    # only the velocity: the position carries on from where it is
    sim.set_indenter(velocity=(0.0, 0.0, 0.0))
    here = sim.indenter.position
    sim.step(2)
    assert sim.indenter.position == here
    assert sim.indenter.motion == "manual"


def test_set_indenter_keeps_the_velocity_when_not_given() -> None:
    sim = coarse(**{"indenter.initial_gap": 5e-6})
    sim.step()
    v = sim.indenter.velocity
    assert v[2] < 0.0
    sim.set_indenter(position=(0.1e-3, 0.0, 1e-3))
    dt = sim.dt
    sim.step()
    np.testing.assert_allclose(
        sim.indenter.position, (0.1e-3 + v[0] * dt, v[1] * dt, 1e-3 + v[2] * dt), rtol=1e-12
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"position": (0.0, 0.0)}, r"position must have shape \(3,\)"),
        ({"velocity": [[1.0, 2.0, 3.0]]}, r"velocity must have shape \(3,\)"),
        ({"velocity": (0.0, math.inf, 0.0)}, "velocity: component 1 is inf"),
        ({"position": ("a", "b", "c")}, "position: cannot be converted"),
    ],
    ids=["short", "2-D", "inf", "text"],
)
def test_set_indenter_bad_input(kwargs: dict[str, Any], message: str) -> None:
    sim = coarse()
    with pytest.raises(fvpm.FvpmInputError, match=message):
        sim.set_indenter(**kwargs)
    assert sim.indenter.motion == "path"  # unchanged


def test_indenter_snapshot_is_frozen() -> None:
    ind = coarse().indenter
    with pytest.raises(AttributeError):
        ind.position = (0.0, 0.0, 0.0)  # type: ignore[misc]
    assert repr(ind).startswith("Indenter(position=")


# ---------------------------------------------------------------------------------------
# instabilities
# ---------------------------------------------------------------------------------------


def test_instability_raises_and_keeps_the_last_good_step() -> None:
    sim = coarse(**{"solver.max_speed_factor": 1e-6})
    # the first step that moves a particle (the sphere's first contact) trips the check
    with pytest.raises(fvpm.FvpmError, match=r"numerical instability at step \d+: particle \d+") as info:
        sim.step(100)
    assert isinstance(info.value, fvpm.FvpmInstabilityError)
    assert "P-wave speed" in str(info.value)
    found = re.search(r"at step (\d+):", str(info.value))
    assert found is not None
    k = int(found.group(1))
    assert sim.steps == k - 1  # the last good step is kept
    assert np.all(sim.velocities == 0.0)
    # it fails again the same way, and the state is still usable
    with pytest.raises(fvpm.FvpmInstabilityError, match=f"at step {k}:"):
        sim.run()
    assert sim.steps == k - 1


def test_instability_from_a_scripted_indenter(tmp_path: Path) -> None:
    """A sphere driven at 20 km/s into the specimen throws particles faster than sound."""
    sim = coarse()
    sim.step(2)
    sim.set_indenter(velocity=(0.0, 0.0, -2e4))
    last_good: fvpm.Indenter | None = None
    with pytest.raises(fvpm.FvpmInstabilityError) as info:
        for _ in range(40):
            last_good = sim.indenter
            sim.step()
    found = re.search(r"numerical instability at step (\d+): particle \d+", str(info.value))
    assert found, str(info.value)
    failed = int(found.group(1))
    assert sim.steps == failed - 1
    assert last_good is not None
    assert sim.indenter.position == last_good.position
    assert sim.indenter.force == last_good.force
    x = sim.positions
    z = sim.indenter.position[2]
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(sim.velocities))
    # the outputs of the last good step can still be written, with the error
    summary = sim.save(tmp_path)
    assert summary["steps"] == failed - 1
    assert summary["finished"] is False
    assert "numerical instability" in summary["error"]
    np.testing.assert_array_equal(sim.positions, x)
    assert sim.indenter.position[2] == z


# ---------------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------------


def test_save_writes_parseable_files(finished: fvpm.Simulation, tmp_path: Path) -> None:
    out = tmp_path / "results" / "coarse"
    summary = finished.save(out)
    for name in (
        "forces.csv",
        "summary.json",
        "topography.csv",
        "profile.csv",
        "topography.png",
        "particles_0000.h5",
        "particles.xdmf",
        "case.toml",
    ):
        assert (out / name).is_file(), name

    on_disk = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(on_disk)
    assert on_disk == summary
    assert on_disk["particles"] == finished.particle_count
    assert on_disk["steps"] == finished.steps
    assert on_disk["threads"] >= 1
    assert on_disk["wall_seconds"] > 0.0
    assert on_disk["deleted_particles"] == int(np.sum(~finished.active))
    assert on_disk["finished"] is True and on_disk["error"] is None
    assert on_disk["normal_load_mean_N"] > 0.0
    assert on_disk["tangential_force_mean_N"] > 0.0
    assert on_disk["groove_depth_m"] > 0.0 and on_disk["groove_width_m"] > 0.0
    assert math.isfinite(on_disk["pileup_height_m"])
    assert on_disk["energy_balance_error"] == pytest.approx(
        finished.energies()["relative_error"], rel=1e-12
    )

    with (out / "forces.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t_s", "x_m", "y_m", "z_m", "normal_N", "tangential_N", "lateral_N"]
    table = np.array(rows[1:], dtype=float)
    np.testing.assert_allclose(table, finished.forces(), rtol=1e-6, atol=1e-15)

    with (out / "topography.csv").open() as f:
        topo = list(csv.reader(f))
    assert topo[0] == ["x_m", "y_m", "z_m"]
    assert len(topo) > 10 and all(len(r) == 3 for r in topo[1:])

    assert (out / "particles_0000.h5").read_bytes().startswith(b"\x89HDF\r\n\x1a\n")
    assert "particles_0000.h5:/particles/positions" in (out / "particles.xdmf").read_text()
    for name in ("forces.png", "topography.png", "profile.png"):
        assert (out / name).read_bytes().startswith(b"\x89PNG\r\n\x1a\n"), name


def test_plot_helpers_draw_the_summary_numbers(finished: fvpm.Simulation, tmp_path: Path) -> None:
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    out = tmp_path / "run"
    summary = finished.save(out)
    ax = fvpm.plot_forces(finished)
    dashed = [c for c in ax.collections if c.get_linestyle() and c.get_linestyle()[0][1]]
    means = sorted(seg[0][1] for c in dashed for seg in c.get_segments())
    expected = sorted(
        summary[f"{k}_mean_N"] for k in ("normal_load", "tangential_force", "lateral_force")
    )
    np.testing.assert_allclose(means, expected, rtol=0, atol=0)
    assert any(label.startswith("L (normal)") for label in ax.get_legend_handles_labels()[1])
    ax = fvpm.plot_topography(out)
    assert ax.get_xlabel() == "x along the scratch (mm)"
    ax = fvpm.plot_profile(out)
    assert f"depth {1e6 * summary['groove_depth_m']:.2f} µm" in ax.get_title()

    assert tomllib.loads((out / "case.toml").read_text()) == tomllib.loads(finished.case_text)


def test_save_into_a_file_is_an_os_error(finished: fvpm.Simulation, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OSError):
        finished.save(blocker / "out")


# ---------------------------------------------------------------------------------------
# the GIL and Ctrl-C
# ---------------------------------------------------------------------------------------


def test_gil_is_released_while_stepping() -> None:
    """Other threads run during a step; the stepped object itself is refused to them."""
    sim = coarse()
    t0 = time.perf_counter()
    sim.step(5)
    per_step = (time.perf_counter() - t0) / 5
    n = max(20, int(0.5 / per_step))  # about half a second of stepping
    worker = threading.Thread(target=sim.step, args=(n,))
    start = last = time.perf_counter()
    worst = 0.0
    refused = 0
    worker.start()
    while worker.is_alive():
        now = time.perf_counter()
        worst = max(worst, now - last)
        last = now
        try:
            sim.time  # noqa: B018  (the running step holds the object: refused, no race)
        except RuntimeError as err:
            assert "borrowed" in str(err)
            refused += 1
    total = time.perf_counter() - start
    worker.join()
    assert sim.steps == 5 + n
    assert worst < 0.5 * total, f"the main thread stalled for {worst:.3f} s of {total:.3f} s"
    assert refused > 0


def test_ctrl_c_interrupts_run() -> None:
    # a small step, so that the run lasts far longer than the timer whatever the defaults
    # (~13 s uninterrupted; at the case's CFL ~1 s since session 20's boxes)
    sim = coarse(**{"solver.cfl": 0.05})
    # a shell that starts the suite in the background (`cmd &` without job control) hands
    # Python SIGINT ignored, and then interrupt_main does nothing: Python's own handler is
    # what Ctrl-C reaches in a terminal, so the test installs it
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.3, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.run()
    finally:
        timer.cancel()
        timer.join()
        signal.signal(signal.SIGINT, previous)
    steps, t = sim.steps, sim.time
    assert 0 < steps and t < sim.end_time
    assert not sim.finished
    # the state is that of a completed step: it carries on
    sim.step()
    assert sim.steps == steps + 1 and sim.time > t


WAVE = CASE.parent / "validation" / "wave_speed.toml"


def test_a_general_scene_steps_with_its_history() -> None:
    sim = fvpm.Simulation.from_toml(WAVE, {"end_time": 2e-7, "output.interval": 0.0})
    assert sim.particle_count == 720
    assert sim.tools == []
    before = sim.positions.copy()
    sim.step(3)
    assert sim.steps == 3 and sim.time > 0.0
    assert not np.array_equal(sim.positions, before)
    h = sim.history()
    # the t = 0 row and one per step (output.interval = 0 records every step)
    assert list(h["step"]) == [0.0, 1.0, 2.0, 3.0]
    assert h["t_s"][-1] == sim.time
    assert h["kinetic_J"][-1] == sim.energies()["kinetic"]
    assert sim.forces().shape == (0, 7)
    with pytest.raises(fvpm.FvpmInputError, match="no sphere tool"):
        _ = sim.indenter
    assert sim.run() > 0
    assert sim.finished and math.isclose(sim.time, 2e-7, rel_tol=1e-12)


def test_a_scratch_recipe_has_its_indenter_as_a_tool() -> None:
    sim = fvpm.Simulation.from_toml(CASE, COARSE)
    (tool,) = sim.tools
    assert tool["shape"] == "sphere" and tool["motion"] == "path"
    assert tool["position"] == sim.indenter.position
    assert tool["radius"] == sim.indenter.radius
    assert sim.history() == {}


IMPACT = CASE.parent / "impact.toml"


def test_a_free_ball_moves_by_the_contact_forces() -> None:
    # cases/impact.toml on a coarse specimen for a few hundred ns: the ball flies at
    # 100 m/s, meets the copper and slows down; history() has its trajectory and the
    # books hold its kinetic energy
    coarse = {
        "body[0].scratch_specimen.finest_spacing": 80e-6,
        "body[0].scratch_specimen.refined_radius": 250e-6,
        "body[0].scratch_specimen.total_radius": 0.5e-3,
        "end_time": 3e-7,
        "output.interval": 0.0,
    }
    sim = fvpm.Simulation.from_toml(IMPACT, coarse)
    e0 = sim.energies()
    mass = 7850.0 * 4.0 / 3.0 * math.pi * 200e-6**3
    assert math.isclose(e0["bodies_kinetic"], 0.25 * mass * 100.0**2, rel_tol=1e-12)
    sim.run()
    h = sim.history()
    vz = h["tool0_vz_m_s"]
    assert vz[0] == -100.0 and -100.0 < vz[-1] < -50.0
    assert h["tool0_z_m"][-1] < h["tool0_z_m"][0]
    assert sim.energies()["relative_error"] < 0.05
