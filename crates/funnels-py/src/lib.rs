//! Python bindings of the funnel framework: the module `funnels`.
//!
//! The model ([`funnel_core::FunnelModel`]), its hyperparameters, the contact probe's fit
//! ([`contact_probe::fit`]) and the training loop ([`recovery::Trainer`]) driven by a Python
//! environment object. Every bad input becomes a Python exception; nothing panics into the
//! interpreter. The reader's documentation is `docs/PYTHON.md`; the typed interface is
//! `python/funnels/__init__.pyi`.

#![warn(missing_docs)]

mod convert;
mod env;
mod errors;
mod log;
mod model;
mod params;
mod policy;
mod probe;
mod trainer;
mod types;

use pyo3::prelude::*;

/// The `funnels` Python module.
#[pymodule]
fn funnels(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("SkillFailure", m.py().get_type::<errors::SkillFailure>())?;
    m.add_class::<types::PyStateLayout>()?;
    m.add_class::<types::PyAugmentedState>()?;
    m.add_class::<types::PySkill>()?;
    m.add_class::<types::PyTransition>()?;
    m.add_class::<params::PyFunnelParams>()?;
    m.add_class::<params::PyTrainerParams>()?;
    m.add_class::<model::PyFunnelModel>()?;
    m.add_class::<policy::PyGreedyPolicy>()?;
    m.add_class::<trainer::PyTrainer>()?;
    m.add_function(wrap_pyfunction!(probe::contact_modes, m)?)?;
    m.add_function(wrap_pyfunction!(probe::probe_fit, m)?)?;
    m.add_function(wrap_pyfunction!(probe::probe_perturbations, m)?)?;
    m.add_function(wrap_pyfunction!(log::load_experiences, m)?)?;
    m.add_function(wrap_pyfunction!(trainer::environment_seed, m)?)?;
    Ok(())
}
