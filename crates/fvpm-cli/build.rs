//! With the `mpi` feature: write MPI's library folder (`MPI_LIB_DIR`, exported by
//! scripts/mpi-env.sh) into the binaries' run path, so that `mpirun fvpm ...` finds
//! libmpi.so without LD_LIBRARY_PATH. Nothing without the feature.

fn main() {
    println!("cargo:rerun-if-env-changed=MPI_LIB_DIR");
    if std::env::var_os("CARGO_FEATURE_MPI").is_none() {
        return;
    }
    if let Some(dir) = std::env::var_os("MPI_LIB_DIR") {
        let dir = dir.to_string_lossy();
        if !dir.is_empty() {
            println!("cargo:rustc-link-arg-bins=-Wl,-rpath,{dir}");
        }
    }
}
