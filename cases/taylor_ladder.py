#!/usr/bin/env python3
"""The Taylor bar's resolution ladder: length and impact-face radius against R0/dx.

Runs `benches/examples/taylor_case.rs` (built if needed) on a Taylor case file of
cases/validation/ at several layer counts n. Each rung keeps the file's bar (L0, R0): the
spacing is dx = L0/(n - 1/2), with n layers, length n dx and base -dx/2, so that layer 0
lies on the mirror wall, as in the file itself. For each rung it prints R0/dx, particles,
steps, L and R and their errors against the reference, and the change of R from the rung
before. The ladder converges when that change shrinks toward zero.

References (docs/validation.md): copper (taylor.toml) L 21.45 mm and R 7.1 mm (FE codes
21.42-21.55 and 7.11-7.29); steel (taylor_steel.toml) L 26.54 mm and R 5.593 mm (DynELA and
Abaqus). Tolerances of issue 12: L +-3 %, R +-5 %.

Usage:  python3 cases/taylor_ladder.py [--case taylor_steel.toml] [--layers 33 41 51 65]
        [--threads 2] [--set KEY=VALUE ...]
e.g. the configuration whose ladder levels off (sessions 12-13):
        python3 cases/taylor_ladder.py --set solver.h_follows_stretch=true \\
            --set solver.h_per_axis=true
The rungs 33/41/51/65 are R0/dx = 3.2/4/5/6.37. On 2 threads of a 2-core machine the
rung 65 takes about 35 min with per-axis boxes, and the three coarser rungs about
15 min together.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = {  # case file: (L mm, R mm)
    "taylor.toml": (21.45, 7.1),
    "taylor_steel.toml": (26.54, 5.593),
}
RESULT = re.compile(
    r"(\d+) particles, (\d+) steps, ([\d.]+) s: L = ([\d.]+) mm, R = ([\d.]+) mm"
)


def example() -> Path:
    subprocess.run(
        ["cargo", "build", "--release", "-q", "-p", "fvpm-benches", "--example", "taylor_case"],
        cwd=ROOT,
        check=True,
    )
    return ROOT / "target" / "release" / "examples" / "taylor_case"


def bar(case: Path) -> tuple[float, float, float]:
    """(L0, R0, dx) of the case file's first body, a cylinder whose base is at -dx/2."""
    body = tomllib.loads(case.read_text())["body"][0]
    dx, cyl = body["spacing"], body["cylinder"]
    if abs(cyl["base"][2] + dx / 2.0) > 1e-9 * dx:
        raise SystemExit(f"taylor_ladder: {case}: the bar's base is not at -dx/2 (layer 0 on the wall)")
    layers = round(cyl["length"] / dx)  # the file's n dx
    return (layers - 0.5) * dx, cyl["radius"], dx


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default="taylor.toml", help="a file of cases/validation/")
    ap.add_argument("--layers", type=int, nargs="+", default=[33, 41, 51, 65])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], help="extra key=value override")
    args = ap.parse_args()
    case = ROOT / "cases" / "validation" / args.case
    if not case.is_file():
        print(f"taylor_ladder: no case file {case}", file=sys.stderr)
        return 2
    ref = REFERENCE.get(args.case)
    l0, r0, _ = bar(case)
    exe = example()
    env = dict(os.environ, RAYON_NUM_THREADS=str(args.threads))
    rows, last_r = [], None
    print(f"{args.case}: L0 = {l0 * 1e3:.3f} mm, R0 = {r0 * 1e3:.3f} mm; overrides: {' '.join(args.set) or 'none'}")
    for n in args.layers:
        if n < 2:
            print(f"taylor_ladder: --layers {n}: at least 2 layers", file=sys.stderr)
            return 2
        dx = l0 / (n - 0.5)
        sets = [
            f"body[0].spacing={dx!r}",
            f"body[0].cylinder.length={n * dx!r}",
            f"body[0].cylinder.base=[0,0,{-dx / 2.0!r}]",
            *args.set,
        ]
        out = subprocess.run([str(exe), str(case), repr(r0), *sets], env=env, capture_output=True, text=True)
        m = RESULT.search(out.stdout)
        if out.returncode != 0 or m is None:
            print(out.stdout + out.stderr, file=sys.stderr)
            print(f"taylor_ladder: the rung with {n} layers failed", file=sys.stderr)
            return 1
        parts, steps, wall, length, radius = m.groups()
        length, radius = float(length), float(radius)
        step = "" if last_r is None else f"{radius - last_r:+.3f}"
        err = ("", "") if ref is None else (f"{100 * (length / ref[0] - 1):+.1f} %", f"{100 * (radius / ref[1] - 1):+.1f} %")
        rows.append((f"{r0 / dx:.2f}", parts, steps, wall, f"{length:.3f}", err[0], f"{radius:.3f}", err[1], step))
        last_r = radius
        print(f"  R0/dx {r0 / dx:.2f}: L {length:.3f} mm, R {radius:.3f} mm ({wall} s)", flush=True)
    print()
    print("| R0/Δx | particles | steps | wall s | L (mm) | L err | R (mm) | R err | R − R of the rung before (mm) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
