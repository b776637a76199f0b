#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

use faer::Mat;
use faer::linalg::solvers::SolveLstsq;
use serde::{Deserialize, Serialize};

/// A 3-vector (centimetres in the task frame wherever this crate uses one).
pub type Vec3 = [f64; 3];

/// Something the probe can perturb: a robot under an impedance controller, a mock, hardware.
///
/// One call is one probe sample: displace the desired end-effector position by `dx_d`
/// (relative to the current hold position, task frame, cm), let it settle, report the actual
/// displacement `dx` of the end-effector from where it was before the call (cm), then go back
/// to the hold position and settle again, so the next call starts from the same place.
pub trait Perturb {
    /// What can go wrong on the target (a diverging simulation, a hardware fault).
    type Error: std::error::Error + Send + Sync + 'static;

    /// Applies one perturbation `dx_d` (cm) and returns the observed displacement `dx` (cm).
    fn perturb(&mut self, dx_d: Vec3) -> Result<Vec3, Self::Error>;
}

/// Probe settings as written in a config file; validate with [`ProbeParams::check`].
///
/// Defaults: the six perturbations `+/- size` along x, y and z, `size = 0.5` cm (our choice:
/// half the paper's 1 cm action noise, small enough to read the constraint at the current
/// contact rather than at a wall a centimetre away, large enough that controller error,
/// about 0.05 cm on the Sawyer, stays a tenth of it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProbeParams {
    /// Perturbations `dx_d` in cm, in the order they are applied. Empty: the default axis set
    /// `+/- size` along x, y, z.
    pub perturbations: Vec<Vec3>,
    /// Size of the default axis perturbations, cm (ignored when `perturbations` is given).
    pub size_cm: f64,
    /// Relative singular-value floor under which the perturbation set counts as degenerate
    /// (it must span all three axes).
    pub rank_tolerance: f64,
}

impl Default for ProbeParams {
    fn default() -> Self {
        Self {
            perturbations: Vec::new(),
            size_cm: 0.5,
            rank_tolerance: 1e-6,
        }
    }
}

impl ProbeParams {
    /// Sets an explicit perturbation set (cm).
    pub fn perturbations(mut self, perturbations: Vec<Vec3>) -> Self {
        self.perturbations = perturbations;
        self
    }

    /// Sets the size of the default `+/-` axis perturbations (cm).
    pub fn size_cm(mut self, size_cm: f64) -> Self {
        self.size_cm = size_cm;
        self
    }

    /// Validates the parameters: every perturbation finite, the set spanning all three axes,
    /// the size and tolerance positive.
    pub fn check(&self) -> Result<ProbeConfig, ConfigError> {
        if !(self.rank_tolerance.is_finite()
            && self.rank_tolerance > 0.0
            && self.rank_tolerance < 1.0)
        {
            return Err(ConfigError::OutOfRange {
                field: "rank_tolerance",
                value: self.rank_tolerance,
                expected: "in (0, 1)",
            });
        }
        let perturbations = if self.perturbations.is_empty() {
            let s = self.size_cm;
            if !(s.is_finite() && s > 0.0) {
                return Err(ConfigError::OutOfRange {
                    field: "size_cm",
                    value: s,
                    expected: "finite and > 0 (cm)",
                });
            }
            vec![
                [s, 0.0, 0.0],
                [-s, 0.0, 0.0],
                [0.0, s, 0.0],
                [0.0, -s, 0.0],
                [0.0, 0.0, s],
                [0.0, 0.0, -s],
            ]
        } else {
            for (index, p) in self.perturbations.iter().enumerate() {
                if p.iter().any(|v| !v.is_finite()) {
                    return Err(ConfigError::NonFinitePerturbation { index });
                }
            }
            self.perturbations.clone()
        };
        check_span(&perturbations, self.rank_tolerance).map_err(ConfigError::Degenerate)?;
        Ok(ProbeConfig {
            perturbations,
            rank_tolerance: self.rank_tolerance,
        })
    }
}

/// A validated probe configuration (only from [`ProbeParams::check`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeConfig {
    perturbations: Vec<Vec3>,
    rank_tolerance: f64,
}

impl Default for ProbeConfig {
    fn default() -> Self {
        ProbeParams::default()
            .check()
            .expect("the default probe parameters are valid")
    }
}

impl ProbeConfig {
    /// The perturbations `dx_d` (cm), in order.
    pub fn perturbations(&self) -> &[Vec3] {
        &self.perturbations
    }

    /// The relative singular-value floor of the rank check.
    pub fn rank_tolerance(&self) -> f64 {
        self.rank_tolerance
    }
}

/// Invalid probe parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A scalar field outside its range.
    #[error("probe parameter `{field}` = {value} is out of range: expected {expected}")]
    OutOfRange {
        /// The field name.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// What is accepted.
        expected: &'static str,
    },
    /// A perturbation with a NaN or infinite component.
    #[error("probe parameter `perturbations[{index}]` is not finite")]
    NonFinitePerturbation {
        /// Index in `perturbations`.
        index: usize,
    },
    /// The perturbation set does not span three dimensions.
    #[error("probe parameter `perturbations` is degenerate")]
    Degenerate(#[source] FitError),
}

/// Why a least-squares fit of `dx = A dx_d` is impossible.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Fewer than three samples.
    #[error(
        "{samples} perturbation(s) cannot determine a 3x3 map: give at least 3 spanning x, y and z"
    )]
    TooFewSamples {
        /// Number of samples given.
        samples: usize,
    },
    /// The desired displacements do not span three dimensions.
    #[error(
        "the desired displacements span fewer than 3 dimensions (singular values {singular_values:?}, \
         relative floor {tolerance}): add perturbations along the missing axis"
    )]
    RankDeficient {
        /// Singular values of the stacked `dx_d`, largest first.
        singular_values: Vec3,
        /// The relative floor that was applied.
        tolerance: f64,
    },
    /// A sample holds NaN or infinity.
    #[error("sample {index} is not finite (dx_d {dx_d:?}, dx {dx:?})")]
    NonFinite {
        /// Sample index.
        index: usize,
        /// The desired displacement.
        dx_d: Vec3,
        /// The observed displacement.
        dx: Vec3,
    },
    /// The linear-algebra backend failed.
    #[error("singular value decomposition did not converge")]
    Svd,
}

/// A probe that failed.
#[derive(Debug, thiserror::Error)]
pub enum ProbeError<E: std::error::Error + 'static> {
    /// The target failed while applying a perturbation.
    #[error("perturbation {index} ({dx_d:?} cm) failed")]
    Target {
        /// Index of the perturbation.
        index: usize,
        /// The perturbation.
        dx_d: Vec3,
        /// The target's error.
        #[source]
        source: E,
    },
    /// The samples could not be fitted.
    #[error("fitting dx = A dx_d failed")]
    Fit(#[source] FitError),
}

/// One probe sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Desired displacement, cm.
    pub dx_d: Vec3,
    /// Observed displacement, cm.
    pub dx: Vec3,
}

/// The least-squares fit of `dx = A dx_d`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// The full map `A` (row-major: `a[i][j]` maps `dx_d[j]` to `dx[i]`). Dimensionless.
    pub a: [Vec3; 3],
    /// The contact-mode observation `o_m = diag(A)`: about 1 along a free axis, about 0 along
    /// an axis blocked both ways, in between along an axis blocked one way.
    pub diag: Vec3,
    /// Fit residual `|| dX - dX_d A^T ||_F`, cm (0 when a linear map explains every sample).
    pub residual_cm: f64,
}

/// The outcome of a probe: the fit and the samples it came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProbeResult {
    /// The fitted map.
    pub fit: Fit,
    /// The samples, in the order applied.
    pub samples: Vec<Sample>,
}

impl ProbeResult {
    /// The contact-mode observation `o_m = diag(A)`.
    pub fn mode(&self) -> Vec3 {
        self.fit.diag
    }
}

/// Runs every perturbation of `config` on `target` and fits `dx = A dx_d`.
pub fn probe<T: Perturb>(
    target: &mut T,
    config: &ProbeConfig,
) -> Result<ProbeResult, ProbeError<T::Error>> {
    let mut samples = Vec::with_capacity(config.perturbations.len());
    for (index, &dx_d) in config.perturbations.iter().enumerate() {
        let dx = target.perturb(dx_d).map_err(|source| ProbeError::Target {
            index,
            dx_d,
            source,
        })?;
        samples.push(Sample { dx_d, dx });
    }
    let fit = fit(&samples, config.rank_tolerance).map_err(ProbeError::Fit)?;
    Ok(ProbeResult { fit, samples })
}

fn check_span(dx_d: &[Vec3], tolerance: f64) -> Result<(), FitError> {
    if dx_d.len() < 3 {
        return Err(FitError::TooFewSamples {
            samples: dx_d.len(),
        });
    }
    let x = Mat::<f64>::from_fn(dx_d.len(), 3, |i, j| dx_d[i][j]);
    let s = x.singular_values().map_err(|_| FitError::Svd)?;
    let singular_values = [s[0], s[1], s[2]];
    if !(singular_values[0] > 0.0 && singular_values[2] > tolerance * singular_values[0]) {
        return Err(FitError::RankDeficient {
            singular_values,
            tolerance,
        });
    }
    Ok(())
}

/// Fits `dx = A dx_d` to `samples` by least squares (column-pivoted QR, faer).
///
/// `rank_tolerance` is the relative singular-value floor under which the desired
/// displacements count as degenerate ([`FitError::RankDeficient`]).
pub fn fit(samples: &[Sample], rank_tolerance: f64) -> Result<Fit, FitError> {
    for (index, s) in samples.iter().enumerate() {
        if s.dx_d.iter().chain(s.dx.iter()).any(|v| !v.is_finite()) {
            return Err(FitError::NonFinite {
                index,
                dx_d: s.dx_d,
                dx: s.dx,
            });
        }
    }
    let dx_d: Vec<Vec3> = samples.iter().map(|s| s.dx_d).collect();
    check_span(&dx_d, rank_tolerance)?;
    let n = samples.len();
    // dX (n x 3) = dX_d (n x 3) A^T.
    let x = Mat::<f64>::from_fn(n, 3, |i, j| samples[i].dx_d[j]);
    let y = Mat::<f64>::from_fn(n, 3, |i, j| samples[i].dx[j]);
    let at = x.col_piv_qr().solve_lstsq(&y);
    let mut a = [[0.0; 3]; 3];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = at[(j, i)];
        }
    }
    let mut residual2 = 0.0;
    for s in samples {
        for (i, row) in a.iter().enumerate() {
            let pred: f64 = (0..3).map(|j| row[j] * s.dx_d[j]).sum();
            residual2 += (s.dx[i] - pred).powi(2);
        }
    }
    Ok(Fit {
        diag: [a[0][0], a[1][1], a[2][2]],
        a,
        residual_cm: residual2.sqrt(),
    })
}

#[cfg(test)]
mod tests;
