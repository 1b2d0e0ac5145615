#!/usr/bin/env python3
"""How much of a run's load ripple is chatter: the spread of the loads of forces.csv, raw and
after moving means over a few time windows.

A tool's load in fvpm rings at the penalty spring's frequency, f ~ sqrt(alpha) c_p / (2 pi l)
(about 50 MHz for the seed case: alpha = 3, c_p = 4.6 km/s, l = 26.7 um), a period of a few
to a few tens of steps. summary.json's "L = mean +- std" samples the loads every
output.force_interval (20 ns in cases/scratch.toml), which aliases that ringing into the
spread. Run the case with --set output.force_interval=1e-9 and this script separates the two:
the standard deviation of the raw samples, and of their moving means over 5, 20 and 100 ns.
What survives the 100 ns mean is the ripple of the flow itself (the particles passing under
the tool: 0.27 us at 100 m/s and D/15); what the means remove is the spring's chatter.

The window is summary.json's averaging_window_s (the middle half of the slide), or --window
T0 T1 in s.

Usage:  python3 cases/force_ripple.py RUN_DIR [RUN_DIR ...] [--window T0 T1]
Prints one line per run and load: mean, std of the raw samples, std after each moving mean.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys


def moving_std(values: list[float], window: int) -> float:
    """Standard deviation of the moving means of `values` over `window` samples."""
    if window <= 1:
        means = values
    else:
        if len(values) < window:
            return float("nan")
        acc = sum(values[:window])
        means = [acc / window]
        for k in range(window, len(values)):
            acc += values[k] - values[k - window]
            means.append(acc / window)
    mu = sum(means) / len(means)
    return math.sqrt(sum((m - mu) ** 2 for m in means) / len(means))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="run directories holding forces.csv")
    ap.add_argument("--window", type=float, nargs=2, metavar=("T0", "T1"),
                    help="averaging window in s (default: summary.json's averaging_window_s)")
    args = ap.parse_args()
    print(f"{'run':<28} load  mean (N)  std raw  std 5 ns  std 20 ns  std 100 ns  dt_out")
    for run in args.runs:
        path = os.path.join(run, "forces.csv")
        try:
            with open(path, newline="") as fh:
                rows = list(csv.DictReader(fh))
        except OSError as err:
            print(f"{path}: {err}", file=sys.stderr)
            return 2
        window = args.window
        if window is None:
            try:
                with open(os.path.join(run, "summary.json")) as fh:
                    window = json.load(fh)["averaging_window_s"]
            except (OSError, KeyError, ValueError) as err:
                print(f"{run}: no averaging window in summary.json ({err}); give --window",
                      file=sys.stderr)
                return 2
        rows = [r for r in rows if window[0] <= float(r["t_s"]) <= window[1]]
        if len(rows) < 3:
            print(f"{path}: fewer than 3 rows in the window {window} s", file=sys.stderr)
            return 2
        t = [float(r["t_s"]) for r in rows]
        dt = (t[-1] - t[0]) / (len(t) - 1)
        for key, label in (("normal_N", "L"), ("tangential_N", "F")):
            vals = [float(r[key]) for r in rows]
            mean = sum(vals) / len(vals)
            spreads = [moving_std(vals, max(1, round(w / dt))) for w in (0.0, 5e-9, 20e-9, 100e-9)]
            cells = "  ".join(f"{s:8.2f}" for s in spreads)
            print(f"{run:<28} {label}    {mean:8.2f}  {cells}  {dt * 1e9:.1f} ns")
    return 0


if __name__ == "__main__":
    sys.exit(main())
