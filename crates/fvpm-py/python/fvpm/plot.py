"""Pictures of a scratch run for notebooks, with matplotlib (optional: ``pip install
fvpm[plot]``).

Each function takes a :class:`fvpm.Simulation` (its results are written to a temporary
folder by :meth:`Simulation.save` first) or the output folder of a finished run (the CLI's
``out/scratch``), and draws on ``ax`` (a new figure if None); it returns the axes. The
numbers are those of the run's files: the mean lines and the groove metrics are read from
``summary.json``, as the PNG pictures the run writes itself (``fvpm plot`` redraws those).
"""

from __future__ import annotations

import importlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from fvpm._fvpm import Simulation

__all__ = ["plot_forces", "plot_profile", "plot_topography"]

Source = Simulation | str | os.PathLike[str]


def _pyplot() -> Any:
    try:
        return importlib.import_module("matplotlib.pyplot")
    except ImportError as e:
        raise ImportError(
            "fvpm's plot helpers need matplotlib: pip install fvpm[plot]"
        ) from e


def _axes(ax: Any) -> Any:
    if ax is not None:
        return ax
    _, new = _pyplot().subplots(figsize=(10, 5))
    return new


def _read(source: Source, names: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """summary.json and the CSV files `names` (as dicts of float64 columns)."""

    def load(folder: Path) -> tuple[dict[str, Any], dict[str, Any]]:
        summary = json.loads((folder / "summary.json").read_text())
        tables: dict[str, Any] = {}
        for name in names:
            a: Any = np.genfromtxt(folder / name, delimiter=",", names=True, dtype=np.float64)
            tables[name] = {k: np.atleast_1d(a[k]) for k in a.dtype.names or ()}
        return summary, tables

    if isinstance(source, Simulation):
        with tempfile.TemporaryDirectory(prefix="fvpm-plot-") as tmp:
            source.save(tmp)
            return load(Path(tmp))
    return load(Path(source))


def plot_forces(source: Source, ax: Any = None) -> Any:
    """L, F and the lateral force against the sliding distance (mm), the averaging window
    shaded, with each load's mean ± std of summary.json."""
    s, t = _read(source, ["forces.csv"])
    f = t["forces.csv"]
    ax = _axes(ax)
    dist = lambda time: 1e3 * s["slide_speed_m_s"] * (time - s["slide_start_s"])  # noqa: E731
    x = dist(f["t_s"])
    w0, w1 = (dist(v) for v in s["averaging_window_s"])
    if x.size and x.min() < 0.0:
        ax.axvspan(x.min(), 0.0, color="tab:red", alpha=0.1, label="descent")
    ax.axvspan(w0, w1, color="k", alpha=0.06, label="averaging window")
    for col, key, name, colour in [
        ("normal_N", "normal_load", "L (normal)", "tab:blue"),
        ("tangential_N", "tangential_force", "F (tangential)", "tab:orange"),
        ("lateral_N", "lateral_force", "lateral", "tab:green"),
    ]:
        m, sd = s[f"{key}_mean_N"], s[f"{key}_std_N"]
        ax.plot(x, f[col], color=colour, label=f"{name}: {m:.3f} ± {sd:.3f} N")
        ax.hlines(m, w0, w1, colors=colour, linestyles="dashed")
        ax.fill_between([w0, w1], m - sd, m + sd, color=colour, alpha=0.2)
    ax.set_xlabel("sliding distance (mm)")
    ax.set_ylabel("load (N)")
    ax.legend()
    return ax


def plot_topography(source: Source, ax: Any = None) -> Any:
    """The residual height map (µm above the undeformed level; x, y in mm) with a colour
    bar and the mid-slide cross-section."""
    s, t = _read(source, ["topography.csv"])
    g = t["topography.csv"]
    ys = np.unique(g["y_m"])
    nx = g["x_m"].size // ys.size
    z = 1e6 * (g["z_m"].reshape(ys.size, nx) - s["reference_level_m"])
    x = 1e3 * g["x_m"][:nx]
    ax = _axes(ax)
    image = ax.pcolormesh(x, 1e3 * ys, z, cmap="viridis", shading="nearest")
    ax.figure.colorbar(image, ax=ax, label="height (µm)")
    ax.axvline(1e3 * s["profile_x_m"], color="w", linestyle="--", label="cross-section")
    ax.set_aspect("equal")
    ax.set_xlabel("x along the scratch (mm)")
    ax.set_ylabel("y (mm)")
    return ax


def plot_profile(source: Source, ax: Any = None) -> Any:
    """The mid-slide cross-section (µm) with the undeformed level, and the groove depth,
    width and pile-up of summary.json in the title."""
    s, t = _read(source, ["profile.csv"])
    p = t["profile.csv"]
    ax = _axes(ax)
    y, z = 1e6 * p["y_m"], 1e6 * (p["z_m"] - s["reference_level_m"])
    ax.plot(y, z, color="#b87333")
    ax.fill_between(y, z, np.nanmin(z), color="#b87333", alpha=0.3)
    ax.axhline(0.0, color="k", linestyle="--", alpha=0.6, label="undeformed level")
    ax.set_title(
        f"depth {1e6 * s['groove_depth_m']:.2f} µm, width {1e6 * s['groove_width_m']:.1f} µm,"
        f" pile-up {1e6 * s['pileup_height_m']:.2f} µm"
    )
    ax.set_xlabel("y across the scratch (µm)")
    ax.set_ylabel("height (µm)")
    ax.legend()
    return ax
