//! The fvpm command-line interface (a thin front end over `fvpm-core`).

/// Entry point shared by the `fvpm` binary and the Python package's console script.
pub fn main_with_args<I, T>(_args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    eprintln!("fvpm: not yet implemented");
    1
}
