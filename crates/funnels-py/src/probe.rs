//! The contact probe's fit `dx = A dx_d`, `o_m = diag(A)`.

use contact_probe::{Fit, ProbeParams, Sample};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{matrix, to_numpy, to_numpy_shaped};
use crate::errors::value;

fn fitted(
    dx_desired: &Bound<'_, PyAny>,
    dx_actual: &Bound<'_, PyAny>,
    rank_tolerance: f64,
) -> PyResult<Fit> {
    if !(rank_tolerance.is_finite() && rank_tolerance > 0.0 && rank_tolerance < 1.0) {
        return Err(value(format!(
            "invalid parameter `rank_tolerance` = {rank_tolerance}: must lie in (0, 1)"
        )));
    }
    let (d, n) = matrix(dx_desired, "dx_desired", None, 3)?;
    let (x, _) = matrix(dx_actual, "dx_actual", Some(n), 3)?;
    let samples: Vec<Sample> = (0..n)
        .map(|i| Sample {
            dx_d: [d[3 * i], d[3 * i + 1], d[3 * i + 2]],
            dx: [x[3 * i], x[3 * i + 1], x[3 * i + 2]],
        })
        .collect();
    contact_probe::fit(&samples, rank_tolerance).map_err(|e| value(funnel_core::error_chain(&e)))
}

/// The contact-mode observation `o_m = diag(A)` of the least-squares fit of
/// `dx_actual = A dx_desired` over probe samples (two `(n, 3)` arrays, cm, n >= 3 spanning
/// x, y and z): about 1 along a free axis, about 0 along a blocked one.
#[pyfunction]
#[pyo3(signature = (dx_desired, dx_actual, rank_tolerance = 1e-6))]
pub fn contact_modes<'py>(
    dx_desired: &Bound<'py, PyAny>,
    dx_actual: &Bound<'py, PyAny>,
    rank_tolerance: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let fit = fitted(dx_desired, dx_actual, rank_tolerance)?;
    to_numpy(dx_desired.py(), &fit.diag)
}

/// The whole fit: a dict with `a` (3, 3), `diag` (3,) and `residual_cm`.
#[pyfunction]
#[pyo3(signature = (dx_desired, dx_actual, rank_tolerance = 1e-6))]
pub fn probe_fit<'py>(
    dx_desired: &Bound<'py, PyAny>,
    dx_actual: &Bound<'py, PyAny>,
    rank_tolerance: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let py = dx_desired.py();
    let fit = fitted(dx_desired, dx_actual, rank_tolerance)?;
    let flat: Vec<f64> = fit.a.iter().flatten().copied().collect();
    let out = PyDict::new(py);
    out.set_item("a", to_numpy_shaped(py, &flat, (3, 3))?)?;
    out.set_item("diag", to_numpy(py, &fit.diag)?)?;
    out.set_item("residual_cm", fit.residual_cm)?;
    Ok(out)
}

/// The probe's default perturbation set: `+/- size_cm` along x, y and z, a `(6, 3)` array.
#[pyfunction]
#[pyo3(signature = (size_cm = 0.5))]
pub fn probe_perturbations(py: Python<'_>, size_cm: f64) -> PyResult<Bound<'_, PyAny>> {
    let config = ProbeParams::default()
        .size_cm(size_cm)
        .check()
        .map_err(|e| value(funnel_core::error_chain(&e)))?;
    let p = config.perturbations();
    let flat: Vec<f64> = p.iter().flatten().copied().collect();
    to_numpy_shaped(py, &flat, (p.len(), 3))
}
