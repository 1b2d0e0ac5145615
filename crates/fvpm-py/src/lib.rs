//! Python bindings of fvpm: the native module `fvpm._fvpm`.
//!
//! The Python package `fvpm` (in `python/fvpm/`) re-exports everything defined here; the
//! stubs in `python/fvpm/_fvpm.pyi` describe it. The wrappers stay thin: they turn Python
//! inputs into slices, call the pure-Rust API of `fvpm-core` with the GIL released, and turn
//! the results into numpy arrays.
//!
//! Errors:
//! - `fvpm.FvpmError` (subclass of `Exception`) is the base of every error raised here.
//! - `fvpm.FvpmInputError(FvpmError, ValueError)` is raised for bad input (wrong shapes,
//!   non-finite positions, non-positive half-widths, ...), so `except ValueError` works.
//! - `fvpm.FvpmInstabilityError(FvpmError)` is raised when a simulation stops on a numerical
//!   instability (the core's `SolverError`: non-finite state, a particle faster than its
//!   P-wave speed, energy drift, an isolated particle); the state stays at the last good step.
//! - A case that cannot be parsed or is physically impossible raises `FvpmInputError` with
//!   the core's message (file, line and column, key, reason).
//! - File-system errors (a case file that cannot be read, an output folder that cannot be
//!   written) raise `OSError` (its errno subclass, e.g. `FileNotFoundError`) with the path.
//! - Any other failure of the core (a panic: a bug) is raised as a plain `FvpmError` that
//!   carries the panic message, never as a crash of the interpreter.
//!
//! All conversions of core errors into Python exceptions happen in one place, the
//! `From<BindingError> for PyErr` implementation below.
//!
//! Build: maturin (see `pyproject.toml`) enables the `extension-module` cargo feature, so the
//! module does not link libpython. Plain cargo builds of this crate (e.g. `cargo test
//! --workspace`, `cargo clippy --workspace`) link libpython instead and so work as well.

mod simulation;

use std::any::Any;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use fvpm_core::case::CaseError;
use fvpm_core::solver::SolverError;
use fvpm_core::{GeometryError, PairGeometry};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyString, PyTuple, PyType};

create_exception!(
    fvpm,
    FvpmError,
    PyException,
    "Base class of every error raised by fvpm. Raised as such for failures that are not the \
     caller's fault (an internal error of fvpm-core)."
);

create_exception!(
    fvpm,
    FvpmInstabilityError,
    FvpmError,
    "A simulation stopped on a numerical instability (non-finite state, a particle faster \
     than its P-wave speed, energy-balance drift, a particle that lost all its neighbours). \
     The message names the step and the particle; the simulation stays at the last good step."
);

/// `FvpmInputError(FvpmError, ValueError)`: created once per interpreter (two bases, so not
/// expressible with `create_exception!`).
static INPUT_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

const INPUT_ERROR_DOC: &str = "Bad input to an fvpm function: wrong shape or length, \
     non-finite coordinates, non-positive half-widths, a case that cannot be parsed or is \
     physically impossible. Subclass of both FvpmError and ValueError.";

fn input_error_type(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    INPUT_ERROR
        .get_or_try_init(py, || {
            let bases = PyTuple::new(
                py,
                [py.get_type::<FvpmError>(), py.get_type::<PyValueError>()],
            )?;
            let namespace = PyDict::new(py);
            namespace.set_item("__module__", "fvpm")?;
            namespace.set_item("__doc__", INPUT_ERROR_DOC)?;
            let ty = py
                .get_type::<PyType>()
                .call1(("FvpmInputError", bases, namespace))?;
            Ok::<_, PyErr>(ty.cast_into::<PyType>()?.unbind())
        })
        .map(|ty| ty.bind(py))
}

/// Everything that can go wrong in a binding; turned into a Python exception in one place.
pub(crate) enum BindingError {
    /// An argument could not be converted to a float64 numpy array (`source` is numpy's error).
    Conversion {
        argument: &'static str,
        source: PyErr,
    },
    /// An argument has the wrong number of dimensions or the wrong shape.
    Shape(String),
    /// The core rejected the input.
    Geometry(GeometryError),
    /// A bad case file, override or case dict (the core's message names file, line, key).
    Case(CaseError),
    /// A value given to a binding (not a case key) is unusable: the message says why.
    Value(String),
    /// The solver stopped (an instability during a step); `context` says where it stays.
    Solver {
        source: SolverError,
        context: String,
    },
    /// A file could not be written or read.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A Python exception raised along the way (KeyboardInterrupt, conversion errors).
    Python(PyErr),
    /// The core panicked or returned inconsistent arrays: a bug in fvpm, not in the input.
    Internal(String),
}

impl From<BindingError> for PyErr {
    fn from(err: BindingError) -> PyErr {
        Python::attach(|py| {
            let input = |msg: String| match input_error_type(py) {
                Ok(ty) => PyErr::from_type(ty.clone(), msg),
                Err(e) => e,
            };
            match err {
                BindingError::Conversion { argument, source } => {
                    let e = input(format!(
                        "{argument}: cannot be converted to a float64 array ({source})"
                    ));
                    e.set_cause(py, Some(source));
                    e
                }
                BindingError::Shape(msg) => input(msg),
                // Exhaustive on purpose: a new core error variant must be classified here.
                BindingError::Geometry(
                    e @ (GeometryError::LengthMismatch { .. }
                    | GeometryError::NonFinitePosition { .. }
                    | GeometryError::BadHalfWidth { .. }
                    | GeometryError::TooManyParticles { .. }
                    | GeometryError::BoxOverflow { .. }),
                ) => input(e.to_string()),
                BindingError::Case(CaseError::Read { file, source }) => {
                    os_error(&PathBuf::from(file), &source)
                }
                BindingError::Case(
                    e @ (CaseError::Parse { .. }
                    | CaseError::Override { .. }
                    | CaseError::Invalid { .. }),
                ) => input(e.to_string()),
                BindingError::Value(msg) => input(msg),
                // Exhaustive on purpose: a new solver error must be classified here.
                BindingError::Solver { source, context } => {
                    let msg = format!("{source}{context}");
                    match source {
                        SolverError::NonFinite { .. }
                        | SolverError::TooFast { .. }
                        | SolverError::EnergyDrift { .. }
                        | SolverError::Isolated { .. }
                        | SolverError::CrossedPlane { .. }
                        | SolverError::Neighbours { .. } => FvpmInstabilityError::new_err(msg),
                        SolverError::BadOption { .. }
                        | SolverError::BadSetup(_)
                        | SolverError::Material { .. }
                        | SolverError::TimeStepTooLarge { .. } => FvpmError::new_err(msg),
                    }
                }
                BindingError::Io { path, source } => os_error(&path, &source),
                BindingError::Python(e) => e,
                BindingError::Internal(msg) => FvpmError::new_err(msg),
            }
        })
    }
}

impl From<PyErr> for BindingError {
    fn from(err: PyErr) -> Self {
        BindingError::Python(err)
    }
}

/// `OSError(errno, message, path)`: Python picks the errno's subclass (FileNotFoundError,
/// PermissionError, ...) and shows the path.
fn os_error(path: &std::path::Path, source: &std::io::Error) -> PyErr {
    let shown = path.display().to_string();
    match source.raw_os_error() {
        Some(code) => PyOSError::new_err((code, source.to_string(), shown)),
        None => PyOSError::new_err(format!("{shown}: {source}")),
    }
}

/// `numpy.asarray(obj, dtype=numpy.float64)`, as an n-dimensional float64 array.
pub(crate) fn as_f64_array<'py>(
    obj: &Bound<'py, PyAny>,
    argument: &'static str,
) -> Result<Bound<'py, PyArrayDyn<f64>>, BindingError> {
    let py = obj.py();
    let convert = || -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let np = py.import("numpy")?;
        let kwargs = PyDict::new(py);
        kwargs.set_item("dtype", np.getattr("float64")?)?;
        let arr = np.getattr("asarray")?.call((obj,), Some(&kwargs))?;
        Ok(arr.cast_into::<PyArrayDyn<f64>>()?)
    };
    convert().map_err(|source| BindingError::Conversion { argument, source })
}

pub(crate) fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
            format!("({})", parts.join(", "))
        }
    }
}

/// Positions as an owned `Vec<[f64; 3]>` (copied: works for any strides, and the core then
/// runs without the GIL on data no Python thread can modify).
fn read_positions(obj: &Bound<'_, PyAny>) -> Result<Vec<[f64; 3]>, BindingError> {
    let arr = as_f64_array(obj, "positions")?;
    let shape = arr.shape();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(BindingError::Shape(format!(
            "positions must have shape (N, 3); got shape {}",
            shape_text(shape)
        )));
    }
    let ro = arr.readonly();
    let view = ro.as_array();
    Ok(view
        .outer_iter()
        .map(|row| [row[0], row[1], row[2]])
        .collect())
}

fn read_half_widths(obj: &Bound<'_, PyAny>) -> Result<Vec<f64>, BindingError> {
    let arr = as_f64_array(obj, "half_widths")?;
    let shape = arr.shape();
    if shape.len() != 1 {
        return Err(BindingError::Shape(format!(
            "half_widths must have shape (N,); got shape {}",
            shape_text(shape)
        )));
    }
    let ro = arr.readonly();
    Ok(ro.as_array().iter().copied().collect())
}

pub(crate) fn panic_message(payload: &(dyn Any + Send)) -> String {
    let what = if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_owned()
    };
    format!("internal error in fvpm-core: {what}")
}

/// Runs `f` with the GIL released; a panic becomes `BindingError::Internal`.
fn run_detached<T, F>(py: Python<'_>, f: F) -> Result<T, BindingError>
where
    F: FnOnce() -> Result<T, GeometryError> + Send,
    T: Send,
{
    py.detach(move || catch_unwind(AssertUnwindSafe(f)))
        .map_err(|payload| BindingError::Internal(panic_message(payload.as_ref())))?
        .map_err(BindingError::Geometry)
}

pub(crate) fn rows_to_array<'py, const K: usize, T: Copy, U: numpy::Element>(
    py: Python<'py>,
    rows: &[[T; K]],
    convert: impl Fn(T) -> U,
) -> Result<Bound<'py, PyArray2<U>>, BindingError> {
    let flat: Vec<U> = rows.iter().flatten().map(|&v| convert(v)).collect();
    let arr = Array2::from_shape_vec((rows.len(), K), flat)
        .map_err(|e| BindingError::Internal(format!("cannot shape result array: {e}")))?;
    Ok(arr.into_pyarray(py))
}

/// Result of `box_geometry`: read-only attributes holding numpy arrays.
///
/// For a cloud of N particles with M interacting pairs: `volumes (N,)`, `boundary (N, 3)`,
/// `pairs (M, 2)` int64 with i < j (sorted), `gamma_ij (M, 3)` and `gamma_ji (M, 3)`.
/// β_ij = gamma_ij − gamma_ji for the pair (i, j), and β_ji = −β_ij.
#[pyclass(frozen, module = "fvpm", name = "PairGeometry")]
struct PyPairGeometry {
    volumes: Py<PyArray1<f64>>,
    boundary: Py<PyArray2<f64>>,
    pairs: Py<PyArray2<i64>>,
    gamma_ij: Py<PyArray2<f64>>,
    gamma_ji: Py<PyArray2<f64>>,
}

impl PyPairGeometry {
    fn from_core(py: Python<'_>, g: PairGeometry) -> Result<Self, BindingError> {
        let n = g.volumes.len();
        let m = g.pairs.len();
        if g.boundary.len() != n || g.gamma_ij.len() != m || g.gamma_ji.len() != m {
            return Err(BindingError::Internal(format!(
                "inconsistent result from fvpm-core: {n} volumes, {} boundary vectors, \
                 {m} pairs, {} gamma_ij, {} gamma_ji",
                g.boundary.len(),
                g.gamma_ij.len(),
                g.gamma_ji.len()
            )));
        }
        Ok(PyPairGeometry {
            volumes: PyArray1::from_vec(py, g.volumes).unbind(),
            boundary: rows_to_array(py, &g.boundary, |v| v)?.unbind(),
            pairs: rows_to_array(py, &g.pairs, i64::from)?.unbind(),
            gamma_ij: rows_to_array(py, &g.gamma_ij, |v| v)?.unbind(),
            gamma_ji: rows_to_array(py, &g.gamma_ji, |v| v)?.unbind(),
        })
    }
}

#[pymethods]
impl PyPairGeometry {
    /// V_i, the particle volumes, shape (N,), float64 (m³).
    #[getter]
    fn volumes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.volumes.bind(py).clone()
    }

    /// B_i, the free-surface area vectors, shape (N, 3), float64 (m²).
    #[getter]
    fn boundary<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.boundary.bind(py).clone()
    }

    /// The interacting pairs (i, j), i < j, sorted, shape (M, 2), int64.
    #[getter]
    fn pairs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        self.pairs.bind(py).clone()
    }

    /// Γ_ij for each pair (i, j) of `pairs`, shape (M, 3), float64 (m²).
    #[getter]
    fn gamma_ij<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.gamma_ij.bind(py).clone()
    }

    /// Γ_ji for each pair (i, j) of `pairs`, shape (M, 3), float64 (m²).
    #[getter]
    fn gamma_ji<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.gamma_ji.bind(py).clone()
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "PairGeometry(n_particles={}, n_pairs={})",
            self.volumes.bind(py).len(),
            self.pairs.bind(py).shape()[0]
        )
    }
}

/// Exact FVPM geometry of a cloud of box (top-hat) kernels.
///
/// Args:
///     positions: kernel centres, array-like of shape (N, 3), converted to float64.
///     half_widths: box half-widths h_i > 0, array-like of shape (N,), converted to float64.
///
/// Returns:
///     PairGeometry with volumes (N,), boundary (N, 3), pairs (M, 2) int64 (i < j),
///     gamma_ij (M, 3) and gamma_ji (M, 3).
///
/// Raises:
///     FvpmInputError (a ValueError): bad shapes, N mismatch, non-finite positions,
///         half-widths that are not finite and > 0.
///     FvpmError: an internal error of fvpm.
#[pyfunction]
#[pyo3(signature = (positions, half_widths))]
fn box_geometry(
    py: Python<'_>,
    positions: &Bound<'_, PyAny>,
    half_widths: &Bound<'_, PyAny>,
) -> Result<PyPairGeometry, BindingError> {
    let x = read_positions(positions)?;
    let h = read_half_widths(half_widths)?;
    let geometry = run_detached(py, move || fvpm_core::box_geometry(&x, &h))?;
    PyPairGeometry::from_core(py, geometry)
}

/// Native part of the fvpm Python package (use it through `import fvpm`).
#[pymodule]
fn _fvpm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", PyString::new(py, env!("CARGO_PKG_VERSION")))?;
    m.add("FvpmError", py.get_type::<FvpmError>())?;
    m.add("FvpmInputError", input_error_type(py)?)?;
    m.add(
        "FvpmInstabilityError",
        py.get_type::<FvpmInstabilityError>(),
    )?;
    m.add_class::<PyPairGeometry>()?;
    m.add_function(wrap_pyfunction!(box_geometry, m)?)?;
    simulation::register(m)?;
    Ok(())
}
