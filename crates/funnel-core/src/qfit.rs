//! The mean values `q_i` (Sec. IV-A): value iteration over the precomputed weights.

use crate::weights::{WeightMatrix, total_weights};
use crate::{FunnelConfig, FunnelError, QUpdate};

/// What [`fit_q`] needs: the update rule and its sweep controls, from the model's
/// [`FunnelConfig`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct QFitParams {
    pub rule: QUpdate,
    pub gamma: f64,
    pub alpha: f64,
    pub tolerance: f64,
    pub max_sweeps: usize,
}

impl From<&FunnelConfig> for QFitParams {
    fn from(c: &FunnelConfig) -> Self {
        Self {
            rule: c.q_update,
            gamma: c.gamma,
            alpha: c.alpha,
            tolerance: c.tolerance,
            max_sweeps: c.max_sweeps,
        }
    }
}

/// How a value fit ended (the mean values' in [`crate::FitReport::q_fit`], the greedy
/// values' in [`crate::FitReport::greedy_fit`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QFitReport {
    /// Sweeps over all experiences performed.
    pub sweeps: usize,
    /// Whether the largest change fell below the tolerance.
    pub converged: bool,
    /// Largest change of any value in the last sweep.
    pub max_change: f64,
}

/// The paper's rule, one experience at a time in order (`q` changes as it goes).
fn per_sample_sweep(w: &WeightMatrix, q: &mut [f64], gamma: f64, alpha: f64) {
    for t in 0..w.len() {
        let target = w.class_target(w.class[t] as usize, q, gamma);
        let delta = alpha * (target - w.q_input_by(t, |i| q[i]));
        for (i, wt) in w.inputs(t) {
            q[i] += delta * wt;
        }
    }
}

/// Scratch of the averaging sweep: per funnel the total weight (fixed) and the weighted sum
/// of targets, per target class its target.
struct AverageScratch {
    den: Vec<f64>,
    num: Vec<f64>,
    targets: Vec<f64>,
}

/// One averaging sweep: every class's target computed once under the `q` of the sweep's
/// start, one pass accumulates per funnel the weighted sum of its experiences' targets, then
/// every `q_i` moves by `alpha` towards their average.
fn average_sweep(
    w: &WeightMatrix,
    q: &mut [f64],
    (gamma, alpha): (f64, f64),
    s: &mut AverageScratch,
) {
    for (c, target) in s.targets.iter_mut().enumerate() {
        *target = w.class_target(c, q, gamma);
    }
    s.num.fill(0.0);
    for (t, &c) in w.class.iter().enumerate() {
        let target = s.targets[c as usize];
        for (i, wt) in w.inputs(t) {
            s.num[i] += wt * target;
        }
    }
    for (i, qi) in q.iter_mut().enumerate() {
        let (num, den) = (s.num[i], s.den[i]);
        if den > 0.0 {
            *qi += alpha * (num / den - *qi);
        }
    }
}

/// Sweeps the update rule over all experiences until the largest change of any `q_i` is
/// below the tolerance or the sweep budget is spent. `q` holds the initial values and
/// receives the result. A non-finite or runaway value is an error (the previous values are
/// left in `q`).
pub(crate) fn fit_q(
    w: &WeightMatrix,
    q: &mut [f64],
    p: QFitParams,
) -> Result<QFitReport, FunnelError> {
    let nf = q.len();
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
    let r_max = w.reward.iter().fold(0.0f64, |m, r| m.max(r.abs()));
    let bound =
        1e3 * (r_max / (1.0 - p.gamma)).max(1.0) + q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut scratch = AverageScratch {
        den: total_weights(w, nf),
        num: vec![0.0; nf],
        targets: vec![0.0; w.cls_reward.len()],
    };
    let mut prev = q.to_vec();
    for sweep in 1..=p.max_sweeps {
        prev.copy_from_slice(q);
        match p.rule {
            QUpdate::PerSample => per_sample_sweep(w, q, p.gamma, p.alpha),
            QUpdate::TargetAverage => average_sweep(w, q, (p.gamma, p.alpha), &mut scratch),
        }
        let changes = q.iter().zip(&prev).map(|(a, b)| (a - b).abs());
        let max_change = changes.fold(0.0f64, f64::max);
        if !max_change.is_finite() || q.iter().any(|v| !v.is_finite() || v.abs() > bound) {
            q.copy_from_slice(&prev);
            return Err(FunnelError::QDiverged { sweep });
        }
        report.sweeps = sweep;
        report.max_change = max_change;
        if max_change < p.tolerance {
            report.converged = true;
            break;
        }
    }
    Ok(report)
}
