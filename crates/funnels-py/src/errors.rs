//! Rust errors as Python exceptions.

use funnel_core::{FunnelError, error_chain};
use pyo3::PyErr;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use recovery::RecoveryError;

create_exception!(
    funnels,
    SkillFailure,
    PyException,
    "Raise it in an environment's reset() or execute() to end the episode as a recorded \
     failure (a diverged simulation, a robot fault), as a Rust environment's error does. \
     Any other exception aborts Trainer.step and reaches its caller."
);

/// A model error: bad data, parameters or files are `ValueError`s.
pub fn funnel(e: FunnelError) -> PyErr {
    match e {
        FunnelError::Serialise { .. } => PyRuntimeError::new_err(error_chain(&e)),
        e => PyValueError::new_err(error_chain(&e)),
    }
}

/// A trainer error: bad parameters, demonstrations or run files are `ValueError`s.
pub fn recovery(e: RecoveryError) -> PyErr {
    match e {
        RecoveryError::Model(f) => funnel(f),
        e @ (RecoveryError::InvalidParam { .. }
        | RecoveryError::InvalidDemonstration { .. }
        | RecoveryError::Parse { .. }
        | RecoveryError::Invalid { .. }) => PyValueError::new_err(error_chain(&e)),
        e => PyRuntimeError::new_err(error_chain(&e)),
    }
}

/// An I/O error on `path`, naming the path (`FileNotFoundError` when it does not exist).
pub fn io(path: &std::path::Path, e: &std::io::Error) -> PyErr {
    let message = format!("{}: {e}", path.display());
    if e.kind() == std::io::ErrorKind::NotFound {
        PyFileNotFoundError::new_err(message)
    } else {
        PyOSError::new_err(message)
    }
}

/// A `ValueError` with `message`.
pub fn value(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// Reads a text file, mapping errors to Python.
pub fn read_text(path: &std::path::Path) -> pyo3::PyResult<String> {
    std::fs::read_to_string(path).map_err(|e| io(path, &e))
}

/// Writes `contents` to `path` atomically (a temporary file beside it, then a rename).
pub fn write_atomic(path: &std::path::Path, contents: &str) -> pyo3::PyResult<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let result = std::fs::write(&tmp, contents).and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(path, &e));
    }
    Ok(())
}
