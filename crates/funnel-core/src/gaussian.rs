//! Multivariate Gaussians: maximum-likelihood fit with an explicit regulariser, log-pdf
//! through a precomputed triangular factor, and the Bhattacharyya distance.

use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, Par, Side};
use serde::{Deserialize, Serialize};

use crate::FunnelError;

const LN_2PI: f64 = 1.837_877_066_409_345_3;

/// A multivariate normal `N(mu, Sigma)` with its factor precomputed once.
///
/// Stores `L^{-1}` (lower triangular, `Sigma = L L^T`) and `ln det Sigma`, so that
/// [`Gaussian::log_pdf`] costs `d(d+1)/2` multiply-adds and never allocates.
/// Serialises as mean and covariance only; loading refactors and so re-validates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GaussianData", into = "GaussianData")]
pub struct Gaussian {
    mean: Vec<f64>,
    /// Row-major `d x d`.
    cov: Vec<f64>,
    /// Row-major lower triangle of `L^{-1}` (full `d x d` storage).
    l_inv: Vec<f64>,
    log_det: f64,
}

/// Serialised form of a [`Gaussian`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GaussianData {
    /// Mean vector.
    pub mean: Vec<f64>,
    /// Covariance, row-major `d x d`.
    pub cov: Vec<f64>,
}

impl TryFrom<GaussianData> for Gaussian {
    type Error = FunnelError;
    fn try_from(d: GaussianData) -> Result<Self, FunnelError> {
        Gaussian::new(d.mean, d.cov)
    }
}

impl From<Gaussian> for GaussianData {
    fn from(g: Gaussian) -> Self {
        GaussianData {
            mean: g.mean,
            cov: g.cov,
        }
    }
}

/// Cholesky factor of a row-major symmetric matrix, as a faer matrix, or `None` if the
/// matrix is not positive definite.
fn cholesky(cov: &[f64], d: usize) -> Option<Mat<f64>> {
    let m = Mat::from_fn(d, d, |i, j| cov[i * d + j]);
    let l = m.llt(Side::Lower).ok()?.L().to_owned();
    let positive = (0..d).all(|i| l[(i, i)].is_finite() && l[(i, i)] > 0.0);
    positive.then_some(l)
}

fn log_det_of(l: &Mat<f64>) -> f64 {
    (0..l.nrows()).map(|i| l[(i, i)].ln()).sum::<f64>() * 2.0
}

impl Gaussian {
    /// A Gaussian from its mean and row-major covariance. The covariance must be symmetric
    /// positive definite and finite.
    pub fn new(mean: Vec<f64>, cov: Vec<f64>) -> Result<Self, FunnelError> {
        let d = mean.len();
        let invalid = |reason: String| Err(FunnelError::InvalidGaussian { reason });
        if d == 0 {
            return invalid("dimension 0".into());
        }
        if cov.len() != d * d {
            let n = cov.len();
            return invalid(format!("covariance has {n} entries, expected {}", d * d));
        }
        if mean.iter().chain(&cov).any(|v| !v.is_finite()) {
            return invalid("non-finite mean or covariance".into());
        }
        for i in 0..d {
            for j in 0..i {
                let (a, b) = (cov[i * d + j], cov[j * d + i]);
                if (a - b).abs() > 1e-9 * (1.0 + a.abs().max(b.abs())) {
                    return invalid(format!("covariance not symmetric at ({i}, {j})"));
                }
            }
        }
        let l = cholesky(&cov, d).ok_or_else(|| FunnelError::NotPositiveDefinite {
            context: format!("a {d}-dimensional Gaussian"),
        })?;
        let log_det = log_det_of(&l);
        let mut inv = Mat::<f64>::identity(d, d);
        solve_lower_triangular_in_place(l.as_ref(), inv.as_mut(), Par::Seq);
        let mut l_inv = vec![0.0; d * d];
        for i in 0..d {
            for j in 0..=i {
                l_inv[i * d + j] = inv[(i, j)];
            }
        }
        if l_inv.iter().any(|v| !v.is_finite()) || !log_det.is_finite() {
            return Err(FunnelError::NotPositiveDefinite {
                context: format!("a {d}-dimensional Gaussian (ill-conditioned)"),
            });
        }
        Ok(Self {
            mean,
            cov,
            l_inv,
            log_det,
        })
    }

    /// Maximum-likelihood fit (mean, covariance divided by `n`) of the rows yielded by
    /// `samples`, plus `regulariser[k]` on the `k`-th diagonal entry.
    ///
    /// One sample, or identical samples, give the regulariser as covariance; a regulariser
    /// with every entry `> 0` makes the result always positive definite.
    pub fn fit<'a, I>(samples: I, regulariser: &[f64]) -> Result<Self, FunnelError>
    where
        I: IntoIterator<Item = &'a [f64]> + Clone,
    {
        let d = regulariser.len();
        let mut mean = vec![0.0; d];
        let mut n = 0usize;
        for x in samples.clone() {
            assert_eq!(
                x.len(),
                d,
                "Gaussian::fit: sample has {} entries, regulariser {d}",
                x.len()
            );
            for (m, v) in mean.iter_mut().zip(x) {
                *m += v;
            }
            n += 1;
        }
        if n == 0 {
            return Err(FunnelError::InvalidGaussian {
                reason: "no samples to fit".into(),
            });
        }
        for m in &mut mean {
            *m /= n as f64;
        }
        let mut cov = vec![0.0; d * d];
        for x in samples {
            for i in 0..d {
                let di = x[i] - mean[i];
                for j in 0..=i {
                    cov[i * d + j] += di * (x[j] - mean[j]);
                }
            }
        }
        for i in 0..d {
            for j in 0..=i {
                let v = cov[i * d + j] / n as f64;
                cov[i * d + j] = v;
                cov[j * d + i] = v;
            }
            cov[i * d + i] += regulariser[i];
        }
        Self::new(mean, cov)
    }

    /// Dimension `d`.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// The mean `mu`.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// The covariance, row-major `d x d`.
    pub fn cov(&self) -> &[f64] {
        &self.cov
    }

    /// `ln det Sigma`.
    pub fn log_det(&self) -> f64 {
        self.log_det
    }

    /// Squared Mahalanobis distance `(x - mu)^T Sigma^{-1} (x - mu)`. Does not allocate.
    ///
    /// # Panics
    /// If `x` does not have dimension `d` (a caller bug).
    #[track_caller]
    #[inline]
    pub fn mahalanobis_sq(&self, x: &[f64]) -> f64 {
        let d = self.mean.len();
        assert_eq!(
            x.len(),
            d,
            "Gaussian: state has {} entries, Gaussian {d}",
            x.len()
        );
        // The same sums in the same order either way; with the difference `x - mu` in a
        // stack array of known length, the compiler unrolls the rows.
        match d {
            0..=8 => self.mahalanobis_sq_small::<8>(x),
            9..=16 => self.mahalanobis_sq_small::<16>(x),
            _ => {
                let mut acc = 0.0;
                for i in 0..d {
                    let row = &self.l_inv[i * d..i * d + i + 1];
                    let mut y = 0.0;
                    for ((l, xv), m) in row.iter().zip(x).zip(&self.mean) {
                        y += l * (xv - m);
                    }
                    acc += y * y;
                }
                acc
            }
        }
    }

    /// [`Gaussian::mahalanobis_sq`] for `d <= N`: `(x - mu)` computed once into a stack
    /// array, then row `i` of `L^{-1} (x - mu)` summed over columns `0..=i` in order.
    #[inline(always)]
    fn mahalanobis_sq_small<const N: usize>(&self, x: &[f64]) -> f64 {
        let d = self.mean.len();
        let mut diff = [0.0; N];
        for ((v, xv), m) in diff.iter_mut().zip(x).zip(&self.mean) {
            *v = xv - m;
        }
        let mut acc = 0.0;
        for i in 0..d {
            let row = &self.l_inv[i * d..i * d + i + 1];
            let mut y = 0.0;
            for (l, v) in row.iter().zip(&diff) {
                y += l * v;
            }
            acc += y * y;
        }
        acc
    }

    /// `ln N(x | mu, Sigma)`. Does not allocate.
    ///
    /// # Panics
    /// If `x` does not have dimension `d` (a caller bug).
    #[track_caller]
    #[inline]
    pub fn log_pdf(&self, x: &[f64]) -> f64 {
        -0.5 * (self.dim() as f64 * LN_2PI + self.log_det + self.mahalanobis_sq(x))
    }

    /// Bhattacharyya distance (closed form for Gaussians):
    /// `1/8 dmu^T S^{-1} dmu + 1/2 ln(det S / sqrt(det S1 det S2))`, `S = (S1 + S2) / 2`,
    /// through the Cholesky factor of `S` (no explicit inverse). Always `>= 0`.
    ///
    /// # Panics
    /// If the dimensions differ (a caller bug).
    #[track_caller]
    pub fn bhattacharyya(&self, other: &Gaussian) -> f64 {
        let d = self.dim();
        assert_eq!(
            other.dim(),
            d,
            "bhattacharyya: dimensions {d} and {}",
            other.dim()
        );
        let avg: Vec<f64> = self
            .cov
            .iter()
            .zip(&other.cov)
            .map(|(a, b)| 0.5 * (a + b))
            .collect();
        // The average of two positive definite matrices is positive definite.
        let Some(l) = cholesky(&avg, d) else {
            return f64::INFINITY;
        };
        let mut diff = Mat::from_fn(d, 1, |i, _| self.mean[i] - other.mean[i]);
        solve_lower_triangular_in_place(l.as_ref(), diff.as_mut(), Par::Seq);
        let maha: f64 = (0..d).map(|i| diff[(i, 0)] * diff[(i, 0)]).sum();
        let log_det_avg = log_det_of(&l);
        let dist = maha / 8.0 + 0.5 * (log_det_avg - 0.5 * (self.log_det + other.log_det));
        dist.max(0.0)
    }
}
