#!/usr/bin/env python3
"""Speed against accuracy: resolution ladders and solver options, with error-vs-time charts.

Runs the CLI (`target/release/fvpm`, built if missing) on cases/scratch.toml with
`--set` overrides and writes

* docs/ladder.md                      the table of every run (wall time, particle-steps/s,
                                      result, error, Pareto flag) and the observed orders
* docs/img/ladder_<study>.png         error against wall time per study, Pareto front marked

Studies (each a list of runs):

* hertz      elastic indentation, delta/R = 0.02, a/dx = 2.0, 2.8, 4.0, 5.7 (and 8.1 with
             --fine); error = |F / F_Hertz - 1| against (4/3) E* R^1/2 delta^3/2
* scratch20  scratch at h_s = 20 um, finest spacing D/5, D/7.5, D/10, D/15 (D/20 with
             --fine), half model, 1 mm of slide; error = the larger of |L/L_ref - 1| and
             |F/F_ref - 1| against the finest run of the ladder
* scratch60  the same at h_s = 60 um (and D/30 with --finest: ~35 min on 2 cores)
* options    h_s = 60 um at D/10 (half model unless stated): geometry interval 1/4/8,
             CFL 0.5/0.8/1.0, hull growth 1.35, full model; error = deviation from the
             default setting at the same resolution

Besides the observed order of the three finest runs, each scratch ladder gets a first-order
fit q = q_inf + c*dx by least squares over its finest runs (three, or four with --finest),
with the largest residual: where the order-p estimate is out of range or noisy, q_inf is
the converged value a first-order scheme tends to.

Usage:  python3 cases/ladder.py [--fine | --finest] [--only hertz scratch20 ...] [--force]
Runs whose summary.json exists are reused unless --force. The machine is shared and noisy:
compare the wall times of one invocation with each other, not across invocations.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
D = 400e-6  # indenter diameter (m)
R = 0.5 * D

# CFL 0.8 throughout (the value the ladder was run with; the option study varies it)
SCRATCH = [
    "solver.cfl=0.8",
    "specimen.scratch_length=1.4e-3",
    "indenter.start_x=0.1e-3",
    "indenter.slide_distance=1e-3",
]


def hertz_runs(fine: bool) -> list[tuple[str, float, list[str]]]:
    out = []
    for dx in [14e-6, 10e-6, 7e-6, 5e-6] + ([3.5e-6] if fine else []):
        out.append((f"dx {dx * 1e6:g} um", dx, [
            f"specimen.finest_spacing={dx:g}",
            f"specimen.refined_radius={12 * dx:g}",
            "specimen.total_radius=600e-6",
            "specimen.scratch_length=0",
            "specimen.growth=1.25",
            "indenter.start_x=0",
            "indenter.slide_distance=0",
            f"indenter.depth={0.02 * R:g}",
            "indenter.descent_speed=5",
            "material.strength.a=1e12",
            "solver.damage_deletion=false",
            "solver.cfl=0.8",
        ]))
    return out


def scratch_runs(depth_um: float, fine: bool, finest: bool = False) -> list[tuple[str, float, list[str]]]:
    out = []
    for div in [5, 7.5, 10, 15] + ([20] if fine else []) + ([30] if finest else []):
        dx = D / div
        out.append((f"D/{div:g}", dx, SCRATCH + [
            f"specimen.finest_spacing={dx:g}",
            f"indenter.depth={depth_um * 1e-6:g}",
            "specimen.half=true",
        ]))
    return out


def option_runs() -> list[tuple[str, float, list[str]]]:
    base = SCRATCH + [f"specimen.finest_spacing={D / 10:g}", "indenter.depth=60e-6"]
    half = ["specimen.half=true"]
    return [
        ("half, geometry every step", D / 10, base + half + ["solver.geometry_interval=1"]),
        ("half, geometry every 4 (default)", D / 10, base + half),
        ("half, geometry every 8", D / 10, base + half + ["solver.geometry_interval=8"]),
        ("half, CFL 0.5", D / 10, base + half + ["solver.cfl=0.5"]),
        ("half, CFL 1.0", D / 10, base + half + ["solver.cfl=1.0"]),
        ("half, growth 1.35", D / 10, base + half + ["specimen.growth=1.35"]),
        ("full model", D / 10, base + ["specimen.half=false"]),
    ]


def run(fvpm: Path, out: Path, sets: list[str], force: bool) -> dict:
    summary = out / "summary.json"
    if summary.exists() and not force:
        return json.loads(summary.read_text())
    out.mkdir(parents=True, exist_ok=True)
    cmd = [str(fvpm), str(ROOT / "cases" / "scratch.toml"), "--quiet", "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    print("running:", " ".join(cmd), flush=True)
    subprocess.run(cmd)
    return json.loads(summary.read_text())


def last_load(out: Path) -> float:
    with open(out / "forces.csv") as f:
        rows = list(csv.DictReader(f))
    return float(rows[-1]["normal_N"])


def hertz_force(depth: float) -> float:
    e, nu = 124e9, 0.34  # seed Table 1
    estar = e / (1 - nu * nu)
    return 4.0 / 3.0 * estar * math.sqrt(R) * depth ** 1.5


def pareto(points: list[tuple[float, float]]) -> list[bool]:
    """True where no other point is both faster and more accurate (or equal in one)."""
    flags = []
    for i, (t, e) in enumerate(points):
        dominated = any((t2 <= t and e2 <= e) and (t2 < t or e2 < e)
                        for j, (t2, e2) in enumerate(points) if j != i)
        flags.append(not dominated)
    return flags


def order_and_limit(hs: list[float], qs: list[float]) -> tuple[float | None, float | None, str]:
    """Observed order p of the three finest runs (h1 < h2 < h3) for unequal refinement
    ratios: d2/d1 = (h3^p - h2^p)/(h2^p - h1^p) with d1 = q2 - q1, d2 = q3 - q2, solved by
    bisection (the right side rises from ln(h3/h2)/ln(h2/h1) at p -> 0), and the Richardson
    estimate q1 - d1/((h2/h1)^p - 1) of the converged value; when the differences do not
    shrink fast enough for any p > 0 (or change sign), say so (p and the limit are then None)."""
    if len(qs) < 3:
        return None, None, "needs three runs"
    (h1, q1), (h2, q2), (h3, q3) = sorted(zip(hs, qs))[:3]
    d1, d2 = q2 - q1, q3 - q2
    if d1 == 0 or d2 == 0:
        return None, None, "differences vanish"
    ratio = d2 / d1
    floor = math.log(h3 / h2) / math.log(h2 / h1)

    def rhs(p: float) -> float:
        return (h3 ** p - h2 ** p) / (h2 ** p - h1 ** p)

    if (d1 > 0) != (d2 > 0) or ratio <= floor or ratio >= rhs(10.0):
        return None, None, (f"not in the asymptotic range (finest differences {d1:+.3g}, then {d2:+.3g}: "
                            f"their ratio {ratio:.3g} matches no order in (0, 10])")
    lo, hi = 1e-9, 10.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if rhs(mid) < ratio:
            lo = mid
        else:
            hi = mid
    p = 0.5 * (lo + hi)
    limit = q1 - d1 / ((h2 / h1) ** p - 1.0)
    return p, limit, f"{p:.2f} (Richardson estimate of the converged value {limit:.4g})"


def order(hs: list[float], qs: list[float]) -> str:
    """The text of [`order_and_limit`]."""
    return order_and_limit(hs, qs)[2]


def first_order_fit(hs: list[float], qs: list[float], n: int) -> str:
    """Least-squares line q = q_inf + c*h through the n finest runs, with its largest
    residual relative to q_inf."""
    pts = sorted(zip(hs, qs))[:n]
    if len(pts) < 3:
        return "needs three runs"
    mh = sum(h for h, _ in pts) / len(pts)
    mq = sum(q for _, q in pts) / len(pts)
    c = sum((h - mh) * (q - mq) for h, q in pts) / sum((h - mh) ** 2 for h, _ in pts)
    q_inf = mq - c * mh
    res = max(abs(q - (q_inf + c * h)) for h, q in pts)
    return (f"q_inf {q_inf:.4g}, slope {c * 1e-6:.3g} per um, largest residual {res:.2g} "
            f"({100 * res / abs(q_inf):.1f} % of q_inf) over the {len(pts)} finest runs")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fine", action="store_true", help="add the finest rung (a/dx 8.1, D/20)")
    ap.add_argument("--finest", action="store_true",
                    help="also add D/30 to the 60 um ladder (implies --fine; ~35 min on 2 cores)")
    ap.add_argument("--only", nargs="+", default=["hertz", "scratch20", "scratch60", "options"])
    ap.add_argument("--force", action="store_true", help="rerun even if a summary exists")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "ladder")
    args = ap.parse_args()
    if args.finest:
        args.fine = True
    fvpm = ROOT / "target" / "release" / "fvpm"
    if not fvpm.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "fvpm-cli"], cwd=ROOT, check=True)

    studies: dict[str, list[dict]] = {}
    if "hertz" in args.only:
        rows = []
        for label, dx, sets in hertz_runs(args.fine):
            out = args.out / "hertz" / label.replace(" ", "_")
            s = run(fvpm, out, sets, args.force)
            ratio = last_load(out) / hertz_force(s["depth_m"])
            rows.append(dict(label=label, h=dx, s=s, value=ratio, error=abs(ratio - 1.0),
                             result=f"F/F_Hertz {ratio:.3f} (a/dx {math.sqrt(R * s['depth_m']) / dx:.1f})"))
        studies["hertz"] = rows
    refs: dict[str, tuple] = {}
    ref_kind: dict[str, str] = {}
    for name, depth in [("scratch20", 20.0), ("scratch60", 60.0)]:
        if name not in args.only and not (name == "scratch60" and "options" in args.only):
            continue
        rows = []
        for label, dx, sets in scratch_runs(depth, args.fine, args.finest and depth == 60.0):
            out = args.out / name / label.replace("/", "_")
            s = run(fvpm, out, sets, args.force)
            rows.append(dict(label=label, h=dx, s=s))
        for r in rows:
            r["value"] = (r["s"]["normal_load_mean_N"], r["s"]["tangential_force_mean_N"])
        # the reference: the Richardson estimates where both observed orders exist, else the
        # finest run
        hs = [r["h"] for r in rows]
        limits = [order_and_limit(hs, [r["value"][q] for r in rows])[1] for q in (0, 1)]
        finest = min(rows, key=lambda r: r["h"])
        ref = tuple(limits) if None not in limits else finest["value"]
        ref_kind[name] = "the Richardson estimates" if None not in limits else f"the finest run ({finest['label']})"
        refs[name] = ref
        for r in rows:
            L, F = r["value"]
            r["error"] = max(abs(L / ref[0] - 1), abs(F / ref[1] - 1))
            r["result"] = f"L {L:.2f} N, F {F:.2f} N"
        if name in args.only:
            studies[name] = rows
    if "options" in args.only:
        rows = []
        for label, dx, sets in option_runs():
            out = args.out / "options" / label.replace(" ", "_").replace(",", "").replace("(", "").replace(")", "")
            s = run(fvpm, out, sets, args.force)
            L, F = s["normal_load_mean_N"], s["tangential_force_mean_N"]
            rows.append(dict(label=label, h=dx, s=s, value=(L, F), result=f"L {L:.2f} N, F {F:.2f} N"))
        # an option's error is what it changes at the same resolution: its deviation from the
        # default setting (against a distant converged value, an option that happens to lower
        # the loads would look more accurate)
        ref = next(r["value"] for r in rows if "(default)" in r["label"])
        for r in rows:
            L, F = r["value"]
            r["error"] = max(abs(L / ref[0] - 1), abs(F / ref[1] - 1))
        studies["options"] = rows

    lines = ["# Speed against accuracy", "",
             "Generated by `python3 cases/ladder.py"
             + (" --finest" if args.finest else " --fine" if args.fine else "") + "` "
             "(2-core machine; wall times compare within one invocation only). A scratch run's "
             "error is the larger of its L and F errors against the Richardson estimates of its "
             "depth where the three finest runs give an observed order for both, else against the "
             "finest run (Leroch et al.'s experiment is not available); an option's error is its "
             "deviation from the default setting. Hertz against the analytic force.", ""]
    for name, rows in studies.items():
        flags = pareto([(r["s"]["wall_seconds"], r["error"]) for r in rows])
        lines += [f"## {name}", ""]
        if name in ref_kind:
            lines += [f"Error against {ref_kind[name]}.", ""]
        if name == "options":
            lines += ["Error: the larger of the L and F deviations from the default setting at the same "
                      "resolution (D/10, 60 um); the resolution error itself is the scratch60 study's.", ""]
        lines += [
                  "| run | particles | steps | wall (s) | particle-steps/s | result | error | Pareto |",
                  "|---|---:|---:|---:|---:|---|---:|:---:|"]
        for r, p in zip(rows, flags):
            s = r["s"]
            lines.append(f"| {r['label']} | {s['particles']} | {s['steps']} | {s['wall_seconds']:.1f} "
                         f"| {s['particle_steps_per_second']:.3g} | {r['result']} | {100 * r['error']:.2f} % "
                         f"| {'yes' if p else ''} |")
        if name.startswith("scratch"):
            hs = [r["h"] for r in rows]
            nfit = 4 if len(rows) >= 6 else 3
            limits = []
            for k, q in [("L", 0), ("F", 1)]:
                qs = [r["value"][q] for r in rows]
                _, limit, text = order_and_limit(hs, qs)
                limits.append(limit)
                lines.append(f"\nObserved order of {k} (three finest runs): " + text)
                lines.append(f"\nFirst-order fit of {k}: " + first_order_fit(hs, qs, nfit))
            if all(lim is not None for lim in limits):
                lines.append("\nEach run against the Richardson estimates (L, F): " + ", ".join(
                    f"{r['label']} {100 * (r['value'][0] / limits[0] - 1):+.1f} % / "
                    f"{100 * (r['value'][1] / limits[1] - 1):+.1f} %" for r in rows))
        if name == "hertz":
            lines.append("\nObserved order of F (three finest runs): "
                         + order([r["h"] for r in rows], [r["value"] for r in rows]))
        lines.append("")
    (ROOT / "docs").mkdir(exist_ok=True)
    (ROOT / "docs" / "ladder.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: table written, charts skipped", file=sys.stderr)
        return 0
    img = ROOT / "docs" / "img"
    img.mkdir(parents=True, exist_ok=True)
    for name, rows in studies.items():
        pts = [(r["s"]["wall_seconds"], max(r["error"], 1e-4)) for r in rows]
        flags = pareto([(r["s"]["wall_seconds"], r["error"]) for r in rows])
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.scatter([p[0] for p in pts], [100 * p[1] for p in pts], c=["C3" if f else "C0" for f in flags])
        for r, p in zip(rows, pts):
            ax.annotate(r["label"], (p[0], 100 * p[1]), fontsize=7, xytext=(3, 3), textcoords="offset points")
        front = sorted(p for p, f in zip(pts, flags) if f)
        ax.plot([p[0] for p in front], [100 * p[1] for p in front], "C3--", lw=1, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time on 2 cores (s)")
        ax.set_ylabel("error (%)")
        ax.set_title(name)
        ax.legend()
        fig.tight_layout()
        fig.savefig(img / f"ladder_{name}.png", dpi=120)
        plt.close(fig)
    print("charts in", img)
    return 0


if __name__ == "__main__":
    sys.exit(main())
