"""A coarse scratch test run from Python: rigid sphere (R = 200 µm) in copper.

Runs cases/scratch.toml on a coarse specimen (about 1200 particles, a few seconds to a
minute depending on the build), writes the CLI's result files, and plots the normal load
L and the tangential force F against the sliding distance.

    python crates/fvpm-py/examples/coarse_scratch.py [--out DIR] [--no-plot]

Needs the fvpm package (``pip install ./crates/fvpm-py``) and, for the plot, matplotlib
(imported only when plotting). Not run by the test suite.
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

import fvpm

CASE = Path(__file__).resolve().parents[3] / "cases" / "scratch.toml"

# a coarse version of the seed case: same copper and sphere, fewer particles, shorter slide
COARSE = {
    "title": "coarse scratch from Python",
    "specimen.finest_spacing": 80e-6,
    "specimen.total_radius": 0.6e-3,
    "specimen.refined_radius": 250e-6,
    "specimen.scratch_length": 0.6e-3,
    "indenter.slide_distance": 0.2e-3,
    "indenter.start_x": 0.1e-3,
    "indenter.depth": 30e-6,
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", type=Path, default=CASE, help="case file (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("out/coarse_scratch"), help="output folder")
    parser.add_argument("--no-plot", action="store_true", help="skip the matplotlib figure")
    args = parser.parse_args()

    sim = fvpm.Simulation.from_toml(args.case, COARSE)
    print(f"{sim.particle_count} particles, dt = {sim.dt:.3e} s, end time {sim.end_time:.3e} s")

    # run in slices to print progress; Ctrl-C stops between steps and keeps a coherent state
    start = time.perf_counter()
    try:
        for k in range(1, 11):
            sim.run(until=k * sim.end_time / 10)
            load, tangential, _ = sim.indenter.load
            print(
                f"{10 * k:3d} %  step {sim.steps:5d}  t = {sim.time:.3e} s  "
                f"L = {load:8.3f} N  F = {tangential:8.3f} N"
            )
    except fvpm.FvpmInstabilityError as err:
        print(f"stopped: {err}", file=sys.stderr)
    except KeyboardInterrupt:
        print(f"interrupted at step {sim.steps}", file=sys.stderr)
    print(f"{sim.steps} steps in {time.perf_counter() - start:.1f} s")

    summary = sim.save(args.out)
    print(
        f"L = {summary['normal_load_mean_N']:.3f} ± {summary['normal_load_std_N']:.3f} N, "
        f"F = {summary['tangential_force_mean_N']:.3f} ± {summary['tangential_force_std_N']:.3f} N, "
        f"energy balance error {summary['energy_balance_error']:.2e} → {args.out}"
    )

    if args.no_plot:
        return 0
    try:
        import matplotlib.pyplot as plt  # lazily: only this example needs matplotlib
    except ImportError:
        print("matplotlib is not installed: pip install matplotlib (or use --no-plot)", file=sys.stderr)
        return 1

    case = tomllib.loads(sim.case_text)
    ind = case["indenter"]
    forces = sim.forces()  # t, x, y, z, L, F, lateral
    t_slide = (ind["depth"] + ind.get("initial_gap", 0.0)) / ind["descent_speed"] + ind.get("dwell", 0.0)
    sliding = forces[forces[:, 0] >= t_slide]
    distance = (sliding[:, 1] - ind["start_x"]) * 1e3  # mm

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(distance, sliding[:, 4], label="normal load L")
    ax.plot(distance, sliding[:, 5], label="tangential force F")
    ax.axhline(0.0, color="grey", linewidth=0.5)
    ax.set_xlabel("sliding distance (mm)")
    ax.set_ylabel("force (N)")
    ax.set_title(f"{case.get('title', '')}: R = {ind['radius'] * 1e6:.0f} µm, depth {ind['depth'] * 1e6:.0f} µm")
    ax.legend()
    fig.tight_layout()
    figure = args.out / "forces.png"
    fig.savefig(figure, dpi=150)
    print(f"figure → {figure}")
    plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
