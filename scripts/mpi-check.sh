#!/usr/bin/env bash
# The MPI tests of scripts/test.sh (issue 15): the CLI built with `--features mpi` runs a
# coarse scratch (the seed case on an 80 µm specimen, 446 steps, the lagged sweep on) on
# 1, 2 and 3 ranks, and each run's forces.csv and loads must equal the one-process run's
# to the last bit. Then a run on 2 ranks writes checkpoints, and its last checkpoint is
# resumed on 3 ranks: the resumed run's forces.csv must equal the uninterrupted one too.
#
#   bash scripts/mpi-check.sh [PLAIN_FVPM]
#
# PLAIN_FVPM is a CLI built without MPI (default target/debug/fvpm, built if missing).
# MPI comes from scripts/mpi-env.sh (PyPI wheels into target/mpi-venv). If it cannot be
# installed the tests are skipped with the reason, and the script exits 0.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PLAIN="${1:-$ROOT/target/debug/fvpm}"
# shellcheck source=scripts/mpi-env.sh
source scripts/mpi-env.sh
if [ "$FVPM_MPI_READY" != 1 ]; then
    echo "SKIPPED: the MPI tests need an MPI (see the message above from scripts/mpi-env.sh)"
    exit 0
fi
mpichversion 2>/dev/null | head -1 || true
# the MPI build goes to its own file: cargo's debug CLI stays the plain one
cargo build --quiet -p fvpm-cli --features mpi --bin fvpm
cp target/debug/fvpm target/fvpm-mpi
cargo build --quiet -p fvpm-cli --bin fvpm
[ -x "$PLAIN" ] || cargo build --quiet -p fvpm-cli --bin fvpm

OUT="$ROOT/target/mpi-check"
rm -rf "$OUT"
TINY=(--set specimen.finest_spacing=80e-6 --set specimen.refined_radius=250e-6
      --set specimen.total_radius=0.5e-3 --set specimen.scratch_length=0.6e-3
      --set indenter.start_x=0.15e-3 --set indenter.slide_distance=0.2e-3
      --set indenter.depth=30e-6 --quiet)
"$PLAIN" run cases/scratch.toml "${TINY[@]}" --out "$OUT/one"

same() {
    # forces.csv byte for byte, and the loads of summary.json
    cmp "$OUT/one/forces.csv" "$1/forces.csv"
    "${PYTHON:-python3}" - "$OUT/one/summary.json" "$1/summary.json" <<'PY'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
keys = ("tool_loads", "energies_J", "steps", "deleted_particles")
bad = [k for k in keys if a[k] != b[k]]
if bad:
    sys.exit(f"{sys.argv[2]}: {bad} differ from the one-process run")
print(f"  {sys.argv[2]}: {b['ranks']} rank(s), {b['steps']} steps, loads and books identical")
PY
}

for np in 1 2 3; do
    mpiexec -n "$np" target/fvpm-mpi run cases/scratch.toml "${TINY[@]}" --threads 1 --out "$OUT/np$np"
    same "$OUT/np$np"
done

# checkpoints written by 2 ranks, the last one resumed on 3
mpiexec -n 2 target/fvpm-mpi run cases/scratch.toml "${TINY[@]}" --threads 1 \
    --set output.checkpoint_interval=1.0e-6 --out "$OUT/ck2"
mpiexec -n 3 target/fvpm-mpi resume "$OUT/ck2/checkpoint.h5" --threads 1 --quiet --out "$OUT/resumed3"
same "$OUT/resumed3"
echo "MPI: 1, 2 and 3 ranks and a resume on another rank count are bit-identical to one process"
