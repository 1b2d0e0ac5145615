#!/usr/bin/env python3
"""Plastic zone and pile-up of the ladder's scratch runs, from their last snapshots.

For each run folder (default: every out/ladder/scratch60/D_* written by cases/ladder.py)
it reads particles_0001.h5 (the final state) and prints, in a slab of 0.1 mm of groove
0.4 mm behind the sphere's centre:

* the cross-section of material with eps_p > 0.1 and with eps_p > 1 (sum of the particle
  volumes m/rho in the slab over the slab length, um^2),
* sum V eps_p over the slab length (um^2), a measure of the plastic deformation left behind,

and the run's pile-up height from its summary.json (um). Needs h5py (the test venv that
scripts/test.sh creates has it):

    target/py-test-venv/bin/python cases/plastic_zone.py [RUN_DIR ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SLAB = 0.1e-3  # slab length along x (m)
BEHIND = 0.4e-3  # slab centre behind the sphere's centre (m)


def measure(run: Path) -> dict:
    with h5py.File(run / "particles_0001.h5", "r") as f:
        p = f["particles"]
        x = p["positions"][:]
        active = p["active"][:].astype(bool)
        eps = p["plastic_strain"][:]
        vol = p["volume"][:]
        centre = f["indenter/centre"][0]
    slab = active & (np.abs(x[:, 0] - (centre[0] - BEHIND)) < 0.5 * SLAB)
    um2 = 1e12 / SLAB
    summary = json.loads((run / "summary.json").read_text())
    return {
        "run": run.name,
        "plastic (eps_p > 0.1)": vol[slab & (eps > 0.1)].sum() * um2,
        "core (eps_p > 1)": vol[slab & (eps > 1.0)].sum() * um2,
        "sum V eps_p": (vol[slab] * eps[slab]).sum() * um2,
        "pile-up (um)": summary["pileup_height_m"] * 1e6,
        "L (N)": summary["normal_load_mean_N"],
    }


def main() -> int:
    runs = [Path(a) for a in sys.argv[1:]]
    if not runs:
        base = ROOT / "out" / "ladder" / "scratch60"
        runs = sorted(base.glob("D_*"), key=lambda d: float(d.name[2:]))
    rows = [measure(r) for r in runs if (r / "particles_0001.h5").exists()]
    if not rows:
        print("no finished runs found (run cases/ladder.py first)", file=sys.stderr)
        return 1
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|---" * len(keys) + "|")
    for r in rows:
        print("| " + " | ".join(r["run"] if k == "run" else f"{r[k]:.1f}" for k in keys) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
