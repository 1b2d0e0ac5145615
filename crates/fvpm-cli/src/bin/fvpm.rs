fn main() {
    // a distributed run (`--features mpi`, under mpirun) starts MPI once, here, and
    // finalises it when the universe is dropped, before the process exits
    #[cfg(feature = "mpi")]
    let universe = fvpm_cli::ranks::init();
    let code = fvpm_cli::main_with_args(std::env::args_os());
    #[cfg(feature = "mpi")]
    drop(universe);
    std::process::exit(code);
}
