fn main() {
    std::process::exit(fvpm_cli::main_with_args(std::env::args_os()));
}
