# Source this file (bash) to get an MPI for fvpm's `mpi` feature without a system install:
#
#   source scripts/mpi-env.sh
#   cargo build --release -p fvpm-cli --features mpi
#   mpirun -np 2 target/release/fvpm run cases/scratch.toml
#
# It makes target/mpi-venv (once, then reuses it) with two PyPI wheels: `mpich` (mpi.h,
# mpicc, libmpi.so, mpiexec/mpirun) and `libclang` (for the bindgen step of the `mpi`
# crate, used only if the system has no libclang). It then puts the venv's bin on PATH and
# exports LIBCLANG_PATH and MPI_LIB_DIR (fvpm-cli's build script writes it into the
# binary's run path, so the binary finds libmpi.so without LD_LIBRARY_PATH).
#
# An MPI already on the machine (mpicc on PATH, e.g. a cluster's module) is used as it is:
# set FVPM_SYSTEM_MPI=1 to skip the venv. On failure FVPM_MPI_READY stays 0 and the reason
# is printed; scripts/test.sh then skips the MPI tests with that message.

FVPM_MPI_READY=0
_fvpm_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ "${FVPM_SYSTEM_MPI:-0}" = 1 ]; then
    if command -v mpicc >/dev/null 2>&1; then
        FVPM_MPI_READY=1
    else
        echo "mpi-env: FVPM_SYSTEM_MPI=1 but no mpicc on PATH" >&2
    fi
else
    _fvpm_venv="$_fvpm_root/target/mpi-venv"
    if [ ! -x "$_fvpm_venv/bin/mpicc" ] || [ ! -d "$_fvpm_venv/lib" ]; then
        rm -rf "$_fvpm_venv"
        if "${PYTHON:-python3}" -m venv "$_fvpm_venv" \
            && "$_fvpm_venv/bin/python" -m pip install --quiet --disable-pip-version-check \
                "mpich>=4.2,<6" "libclang>=16,<20"; then
            echo "mpi-env: installed mpich and libclang into $_fvpm_venv"
        else
            echo "mpi-env: could not install the mpich and libclang wheels from PyPI into $_fvpm_venv" >&2
        fi
    fi
    if [ -x "$_fvpm_venv/bin/mpicc" ]; then
        export PATH="$_fvpm_venv/bin:$PATH"
        export MPI_LIB_DIR="$_fvpm_venv/lib"
        _fvpm_clang="$(ls -d "$_fvpm_venv"/lib/python3*/site-packages/clang/native 2>/dev/null | head -1)"
        if [ -z "${LIBCLANG_PATH:-}" ] && [ -n "$_fvpm_clang" ]; then
            export LIBCLANG_PATH="$_fvpm_clang"
        fi
        FVPM_MPI_READY=1
    fi
fi
export FVPM_MPI_READY
