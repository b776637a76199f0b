//! Fitting the funnel values `q_i` (Sec. IV-A) over precomputed sparse weights.

use crate::{FunnelError, QUpdate};

/// Sparse experience x funnel weights, precomputed once per model update.
///
/// For experience `t`: the normalised weights `phi_i(z_t) / sum_j phi_j(z_t)` over the funnels
/// of its skill (`input`), and for its next state one group per selectable skill `a'` with the
/// weights over that skill's funnels (`next`), so that
/// `Q_t = r_t + gamma max_{a'} sum_i w_i q_i` costs a few multiply-adds.
#[derive(Clone, Debug, Default)]
pub struct WeightMatrix {
    pub(crate) in_start: Vec<usize>,
    pub(crate) in_idx: Vec<u32>,
    pub(crate) in_w: Vec<f64>,
    /// Per experience, range into `grp_start` (groups of the next state).
    pub(crate) next_start: Vec<usize>,
    pub(crate) grp_start: Vec<usize>,
    pub(crate) nx_idx: Vec<u32>,
    pub(crate) nx_w: Vec<f64>,
    pub(crate) reward: Vec<f64>,
    pub(crate) bootstrap: Vec<bool>,
}

impl WeightMatrix {
    /// An empty matrix, ready for [`WeightMatrix::push_input`] etc.
    pub(crate) fn new() -> Self {
        Self {
            in_start: vec![0],
            next_start: vec![0],
            grp_start: vec![0],
            ..Self::default()
        }
    }

    pub(crate) fn push_input(&mut self, weights: &[(u32, f64)]) {
        for &(i, w) in weights {
            self.in_idx.push(i);
            self.in_w.push(w);
        }
        self.in_start.push(self.in_idx.len());
    }

    pub(crate) fn push_next_group(&mut self, weights: &[(u32, f64)]) {
        for &(i, w) in weights {
            self.nx_idx.push(i);
            self.nx_w.push(w);
        }
        self.grp_start.push(self.nx_idx.len());
    }

    pub(crate) fn finish_experience(&mut self, reward: f64, bootstrap: bool) {
        self.next_start.push(self.grp_start.len() - 1);
        self.reward.push(reward);
        self.bootstrap.push(bootstrap);
    }

    /// Number of experiences.
    pub fn len(&self) -> usize {
        self.reward.len()
    }

    /// Whether there are no experiences.
    pub fn is_empty(&self) -> bool {
        self.reward.is_empty()
    }

    /// Number of stored non-zero weights (input and next-state).
    pub fn nnz(&self) -> usize {
        self.in_w.len() + self.nx_w.len()
    }

    #[inline]
    fn q_input(&self, t: usize, q: &[f64]) -> f64 {
        let r = self.in_start[t]..self.in_start[t + 1];
        self.in_idx[r.clone()]
            .iter()
            .zip(&self.in_w[r])
            .map(|(&i, w)| w * q[i as usize])
            .sum()
    }

    /// `max_{a'} Q(z'_t, a')` over the selectable skills, or 0 if there are none.
    #[inline]
    fn v_next(&self, t: usize, q: &[f64]) -> f64 {
        let mut best = f64::NEG_INFINITY;
        for g in self.next_start[t]..self.next_start[t + 1] {
            let r = self.grp_start[g]..self.grp_start[g + 1];
            let v: f64 = self.nx_idx[r.clone()]
                .iter()
                .zip(&self.nx_w[r])
                .map(|(&i, w)| w * q[i as usize])
                .sum();
            best = best.max(v);
        }
        if best.is_finite() { best } else { 0.0 }
    }

    #[inline]
    fn target(&self, t: usize, q: &[f64], gamma: f64) -> f64 {
        self.reward[t]
            + if self.bootstrap[t] {
                gamma * self.v_next(t, q)
            } else {
                0.0
            }
    }

    #[inline]
    fn td_error(&self, t: usize, q: &[f64], gamma: f64) -> f64 {
        self.target(t, q, gamma) - self.q_input(t, q)
    }
}

/// Pseudo-experiences added to every funnel's average by [`QUpdate::TargetAverage`]:
/// `count` of them, each with target `value`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prior {
    /// Number of pseudo-experiences (a weight, like the experiences' own).
    pub count: f64,
    /// Their target.
    pub value: f64,
}

/// How Q fitting ended.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QFitReport {
    /// Sweeps over all experiences performed.
    pub sweeps: usize,
    /// Whether the largest change fell below the tolerance.
    pub converged: bool,
    /// Largest change of any `q_i` in the last sweep.
    pub max_change: f64,
}

/// Sweeps the chosen update rule over all experiences until the largest change of any `q_i`
/// is below `tolerance` or `max_sweeps` is reached. `q` holds the initial values and receives
/// the result. A non-finite value is an error (the previous values are left in `q`).
/// `prior` (used by `TargetAverage` only) joins every funnel's weighted average of targets.
#[allow(clippy::too_many_arguments)]
pub fn fit_q(
    w: &WeightMatrix,
    q: &mut [f64],
    rule: QUpdate,
    gamma: f64,
    alpha: f64,
    tolerance: f64,
    max_sweeps: usize,
    prior: Option<Prior>,
) -> Result<QFitReport, FunnelError> {
    let nf = q.len();
    let mut num = vec![0.0; nf];
    let mut den = vec![0.0; nf];
    let mut prev = q.to_vec();
    let mut report = QFitReport {
        sweeps: 0,
        converged: false,
        max_change: f64::INFINITY,
    };
    if w.is_empty() || nf == 0 {
        report.converged = true;
        report.max_change = 0.0;
        return Ok(report);
    }
    // Every return lies within max|r| / (1 - gamma) of zero; a value far outside that has run
    // away (the fitted values are regression coefficients, so allow a wide margin).
    let r_max = w
        .reward
        .iter()
        .fold(prior.map_or(0.0, |p| p.value.abs()), |m, r| m.max(r.abs()));
    let bound =
        1e3 * (r_max / (1.0 - gamma)).max(1.0) + q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for sweep in 1..=max_sweeps {
        prev.copy_from_slice(q);
        match rule {
            QUpdate::PerSample => {
                for t in 0..w.len() {
                    let delta = alpha * w.td_error(t, q, gamma);
                    let r = w.in_start[t]..w.in_start[t + 1];
                    for (&i, wt) in w.in_idx[r.clone()].iter().zip(&w.in_w[r]) {
                        q[i as usize] += delta * wt;
                    }
                }
            }
            QUpdate::TargetAverage | QUpdate::BatchGradient | QUpdate::BatchAverage => {
                // One pass accumulates, per funnel, the weighted sum of the targets (averager)
                // or of the TD errors (regression forms), with the total weight.
                match prior {
                    Some(p) if rule == QUpdate::TargetAverage => {
                        num.fill(p.count * p.value);
                        den.fill(p.count);
                    }
                    _ => {
                        num.fill(0.0);
                        den.fill(0.0);
                    }
                }
                for t in 0..w.len() {
                    let x = if rule == QUpdate::TargetAverage {
                        w.target(t, q, gamma)
                    } else {
                        w.td_error(t, q, gamma)
                    };
                    let r = w.in_start[t]..w.in_start[t + 1];
                    for (&i, wt) in w.in_idx[r.clone()].iter().zip(&w.in_w[r]) {
                        num[i as usize] += wt * x;
                        den[i as usize] += wt;
                    }
                }
                for i in 0..nf {
                    if den[i] > 0.0 {
                        q[i] += alpha
                            * match rule {
                                QUpdate::TargetAverage => num[i] / den[i] - q[i],
                                QUpdate::BatchAverage => num[i] / den[i],
                                _ => num[i],
                            };
                    }
                }
            }
        }
        let mut max_change: f64 = 0.0;
        for (a, b) in q.iter().zip(&prev) {
            max_change = max_change.max((a - b).abs());
        }
        if !max_change.is_finite() || q.iter().any(|v| !v.is_finite() || v.abs() > bound) {
            q.copy_from_slice(&prev);
            return Err(FunnelError::QDiverged { sweep });
        }
        report.sweeps = sweep;
        report.max_change = max_change;
        if max_change < tolerance {
            report.converged = true;
            break;
        }
    }
    Ok(report)
}
