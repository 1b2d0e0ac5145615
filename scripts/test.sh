#!/usr/bin/env bash
# Runs every test of fvpm: the one command for newcomers and for CI.
#
#   bash scripts/test.sh
#
# Needs only Rust (cargo), Python >= 3.11 with pip and venv, and a C toolchain; everything
# else comes from crates.io and PyPI. Works from any directory.
#
# 0. `scripts/layers.py`: fvpm-core's modules import one way and no two import each other.
# 1. Rust: `cargo test --workspace` (unit, integration and doc tests).
# 2. Python: a private virtual environment in target/py-test-venv (created once, reused),
#    with maturin, numpy, pytest, mypy, h5py, meshio and matplotlib from PyPI; the extension
#    is built as a wheel with
#    `maturin build` (cargo's dev profile, so it reuses the workspace's target/ cache) and
#    installed into that venv; then `python -m pytest crates/fvpm-py/tests` runs there, and
#    `mypy.stubtest` checks the .pyi stubs against the compiled module.
#
# The HDF5 library is built from source by cargo (hdf5-metno-src) and needs cmake >= 3.18:
# if none is on PATH, cmake is installed from PyPI into target/cmake-venv first.
#
# 3. MPI: scripts/mpi-check.sh builds the CLI with `--features mpi` (MPI from PyPI wheels,
#    scripts/mpi-env.sh) and checks that 1, 2 and 3 ranks give the one-process bits.
#
# Environment: PYTHON picks the interpreter that creates the venv (default python3).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

section() {
    printf '\n==== %s ====\n' "$*"
}

START=$SECONDS

if ! cmake --version >/dev/null 2>&1; then
    section "cmake (for the HDF5 build) from PyPI into target/cmake-venv"
    "${PYTHON:-python3}" -m venv "$ROOT/target/cmake-venv"
    "$ROOT/target/cmake-venv/bin/python" -m pip install --quiet --disable-pip-version-check "cmake>=3.18,<5"
    export PATH="$ROOT/target/cmake-venv/bin:$PATH"
fi
cmake --version | head -1

section "Module layers and import cycles: scripts/layers.py"
"${PYTHON:-python3}" scripts/layers.py

section "Rust: cargo test --workspace"
cargo test --workspace --no-fail-fast

section "Python: virtual environment (target/py-test-venv)"
VENV="$ROOT/target/py-test-venv"
VPY="$VENV/bin/python"
if [ -x "$VPY" ] && "$VPY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' 2>/dev/null; then
    echo "reusing $VENV"
else
    rm -rf "$VENV"
    "${PYTHON:-python3}" -m venv "$VENV"
    echo "created $VENV"
fi
"$VPY" -m pip install --quiet --disable-pip-version-check \
    "maturin>=1.16,<2" "numpy>=1.26,<3" "pytest>=8,<10" "mypy>=1.10,<3" \
    "h5py>=3.10,<4" "meshio>=5.3,<6" "matplotlib>=3.7,<4"
"$VPY" -m pip --disable-pip-version-check list 2>/dev/null | grep -iE '^(maturin|numpy|pytest|mypy|h5py|meshio|matplotlib) '

section "Python: build and install the fvpm wheel (maturin)"
WHEELS="$ROOT/target/py-test-wheels"
rm -rf "$WHEELS"
"$VENV/bin/maturin" build \
    --manifest-path crates/fvpm-py/Cargo.toml \
    --interpreter "$VPY" \
    --out "$WHEELS"
"$VPY" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps \
    "$WHEELS"/fvpm-*.whl

# Everything below runs the venv's Python only: no PYTHONPATH, no user site-packages, no
# current directory on sys.path, caches under target/ (not in the source tree).
unset PYTHONPATH PYTHONHOME
export PYTHONNOUSERSITE=1 PYTHONSAFEPATH=1
export PYTHONPYCACHEPREFIX="$ROOT/target/py-test-pycache"

# The package must be the one just installed into the venv, never a global or source copy.
"$VPY" - <<'EOF'
import sys
import fvpm
import fvpm._fvpm

where = fvpm._fvpm.__file__
if not where.startswith(sys.prefix + "/"):
    sys.exit(f"fvpm was imported from {where}, outside the test venv {sys.prefix}")
print(f"fvpm {fvpm.__version__} from {where}")
EOF

section "Python: pytest crates/fvpm-py/tests"
# the independent readers must be there (the HDF5 tests skip without them elsewhere)
"$VPY" -c 'import h5py, meshio; print(f"h5py {h5py.__version__}, meshio {meshio.__version__}")'
# the CLI built by `cargo test` above, for the test that reads a CLI time series
cargo build --quiet -p fvpm-cli --bin fvpm
export FVPM_BIN="$ROOT/target/debug/fvpm"
"$VPY" -m pytest crates/fvpm-py/tests -q -p no:cacheprovider

section "Python: type stubs (mypy.stubtest fvpm)"
# stubtest writes ./.mypy_cache whatever MYPY_CACHE_DIR says: run it from a folder in target/
mkdir -p "$ROOT/target/py-test-stubtest"
(cd "$ROOT/target/py-test-stubtest" && "$VPY" -m mypy.stubtest fvpm)

section "Peer benchmark smoke: benches/peers/run.py --smoke (fvpm and LAMMPS SMD)"
# A tiny scratch scene in fvpm and in LAMMPS TLSPH, so that the peer benchmark harness
# cannot rot: both codes run, their loads are finite, the table prints (seconds once set
# up). The script makes its own venv, target/peers-venv, and installs the PyPI wheels
# lammps (2025.7.22.x, with MACHDYN; an 86 MB wheel) and mpich there on first use (335 MB
# installed; 12 s here with a warm pip cache). It uses the debug CLI built above instead of
# building a release one.
"${PYTHON:-python3}" benches/peers/run.py --smoke --fvpm "$ROOT/target/debug/fvpm" --out "$ROOT/target/peers-smoke"

section "MPI: scripts/mpi-check.sh (1, 2, 3 ranks and a resume, bit-identical to one process)"
# The CLI built with `--features mpi` against the PyPI mpich wheel (scripts/mpi-env.sh
# installs it with libclang into target/mpi-venv on first use), run under mpiexec on a
# coarse scratch. Skipped, with the reason, only if that install is impossible.
bash scripts/mpi-check.sh "$ROOT/target/debug/fvpm"

section "All tests passed ($((SECONDS - START)) s)"
