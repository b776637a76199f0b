//! Hyperparameters: [`FunnelParams`] (plain data, serde, paper defaults) is checked into a
//! [`FunnelConfig`] (private fields), the only type the algorithms accept.

use serde::{Deserialize, Serialize};

use crate::FunnelError;
use crate::migrate::{Retired, Scalar, retired_message};

/// Form of the Q update swept over all experiences (docs/DECISIONS.md, section 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "QUpdateName")]
pub enum QUpdate {
    /// The paper's rule applied one experience at a time with constant `alpha`, in order.
    /// Does not settle when rewards within a funnel differ; available for comparison.
    PerSample,
    /// Averaging of TD targets (default): every `q_i` moved by `alpha` towards the
    /// weight-averaged target `r_t + gamma max Q(z'_t, .)` of the experiences it explains.
    /// `Q` is a convex combination of the `q_i`, so this is value iteration with an averager,
    /// a `gamma`-contraction: it always converges, to values between the smallest and the
    /// largest discounted return.
    TargetAverage,
}

/// The names a file may give [`QUpdate`]: today's, and the retired `BatchGradient` and
/// `BatchAverage`, which are refused with [`retired_message`].
#[derive(Deserialize)]
enum QUpdateName {
    PerSample,
    BatchGradient,
    BatchAverage,
    TargetAverage,
}

impl TryFrom<QUpdateName> for QUpdate {
    type Error = String;
    fn try_from(name: QUpdateName) -> Result<Self, String> {
        const WHERE: &str = "section 4";
        match name {
            QUpdateName::PerSample => Ok(Self::PerSample),
            QUpdateName::TargetAverage => Ok(Self::TargetAverage),
            QUpdateName::BatchGradient => Err(retired_message("q_update", "BatchGradient", WHERE)),
            QUpdateName::BatchAverage => Err(retired_message("q_update", "BatchAverage", WHERE)),
        }
    }
}

/// Which skills are selectable in a state (docs/DECISIONS.md, section 2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SkillGate {
    /// The paper's literal weights: every skill with any funnel is selectable everywhere.
    /// With it the toy task's initial policy collapsed to 0% success in 4 of 20 seeds
    /// (docs/DECISIONS.md, section 2); available for comparison.
    Literal,
    /// Default: in the current region (argmax of the region densities) only skills that have
    /// a funnel in that region are selectable; where the region has none, all skills are.
    /// The same rule is used inside the max of the Q target.
    Region,
}

/// Normalised funnel weights below this are dropped when the weight matrix is precomputed
/// (and the rest renormalised): a sparsity threshold far below any weight that moves a value.
pub const WEIGHT_FLOOR: f64 = 1e-9;

/// The fields of [`FunnelParams`] that were measured, not adopted and removed. A file may
/// hold them with the value the learner now always uses; any other value is refused
/// ([`crate::migrate::Retired::check`]).
pub const RETIRED_FUNNEL_FIELDS: [Retired; 7] = [
    Retired::word("greedy_prior", GREEDY_PRIOR_RULES, "sections 19-23"),
    Retired::word("greedy_cap", &["None", "RealisedReturns"], "section 20"),
    Retired::scalar("greedy_spread_penalty", Scalar::Number(0.0), "section 25"),
    Retired::word("greedy_timeouts", &["Bootstrap", "Fail"], "section 25"),
    Retired::scalar("fail_timeouts", Scalar::Bool(false), "section 27"),
    Retired::scalar("bootstrap_timeouts", Scalar::Bool(true), "section 5"),
    Retired::scalar("weight_floor", Scalar::Number(WEIGHT_FLOOR), "section 1"),
];

/// The rules `greedy_prior` could name; the first is the one the learner now always uses.
const GREEDY_PRIOR_RULES: &[&str] = &["GreedyReturns", "Chain", "Once", "Returns", "RepeatsFail"];

/// Hyperparameters of funnel learning and value fitting.
///
/// Plain data with the paper's defaults (Sec. III-B, IV); deserialisable from RON with any
/// subset of fields. Call [`FunnelParams::check`] to get a usable [`FunnelConfig`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct FunnelParams {
    /// DBSCAN radius `eps_s` for `D_z = ||s_i - s_j|| + w ||o_i - o_j||`, cm. Paper: 2.
    pub eps_s: f64,
    /// Bhattacharyya distance under which two input Gaussians merge. Paper: 0.05.
    pub eps_phi: f64,
    /// DBSCAN `min_samples` (points within `eps_s`, itself included, that make a core point).
    /// Our choice, 3: with 1 every point is a core point, so no state is noise and stray
    /// states form clusters of their own; 3 still keeps rare error modes of 4-5 samples
    /// (docs/MODEL.md).
    pub min_samples: usize,
    /// Use the contact-mode observation in clustering and densities. `false` is the paper's
    /// "without contact modes" ablation.
    pub use_contact_modes: bool,
    /// Weight `w` of the mode term in `D_z`. Paper: 1.
    pub mode_distance_weight: f64,
    /// Variance added to the pose and object diagonal of every fitted covariance, cm^2.
    /// Our choice, 0.1 (sigma 0.3 cm): well under the 1 cm action noise, enough to keep a
    /// coordinate pinned at a wall from dominating the densities.
    pub cov_floor_pose: f64,
    /// Variance added to the mode diagonal of every fitted covariance (dimensionless).
    /// Our choice, 0.01 (sigma 0.1): free (about 1) and blocked (about 0) stay far apart.
    pub cov_floor_mode: f64,
    /// Discount `gamma`. Not given by the paper; our choice 0.95.
    pub gamma: f64,
    /// Step size `alpha` of the Q update. Not given by the paper; our choice 0.5.
    pub alpha: f64,
    /// Q fitting stops when the largest change of any `q_i` in a sweep is below this.
    pub tolerance: f64,
    /// Q fitting stops after this many sweeps whether or not it converged.
    pub max_sweeps: usize,
    /// Form of the Q update.
    pub q_update: QUpdate,
    /// Which skills are selectable in a state.
    pub gate: SkillGate,
    /// Give an input state that is an outlier for every region a region of its own
    /// (docs/DECISIONS.md, section 3). Our choice: true.
    pub novelty: bool,
    /// Chi-square quantile of the squared Mahalanobis distance beyond which a state is an
    /// outlier for a region. Our choice: 0.999.
    pub novelty_quantile: f64,
    /// Pose/object variance of a novelty region, cm^2. Our choice: 1 (the action noise).
    pub novelty_var_pose: f64,
    /// Mode variance of a novelty region. Our choice: 0.01.
    pub novelty_var_mode: f64,
    /// Softmax temperature of the policy. Paper: 1.
    pub temperature: f64,
    /// Pessimistic greedy values: the number of pseudo-experiences, each with the lowest
    /// possible value (the worst reward seen, forever), that shrink every funnel's greedy
    /// value, the input-weighted mean of the discounted returns its experiences realised
    /// while they followed the greedy policy (docs/ALGORITHM.md). A funnel with few
    /// experiences is pulled far towards failure, one with many hardly moves, so the greedy
    /// policy does not switch to a skill on the strength of a few lucky samples. 0 is the
    /// paper's greedy policy on the mean values `q`, without greedy or retry values. Our
    /// choice: 1 (docs/DECISIONS.md sections 16, 21 and 22).
    pub greedy_prior_count: f64,
    /// Retry values per funnel, for a greedy policy that remembers what its episode
    /// executed ([`crate::GreedyPolicy`]): with `n` above 0, a funnel executed for the `k`-th
    /// time in an episode (`k` from 2) is valued by its retry value `min(k - 1, n)`, fitted
    /// on the experiences that executed it for the `k`-th time (`n`: and later) in their
    /// episode, by their most weighted input, and shrunk towards the value one try earlier
    /// by the prior's count (a funnel never retried in the record keeps its first-try
    /// value). The first-try value comes from the first executions alone, and a return that
    /// bootstraps values each funnel by the tries its episode has made so far, as the greedy
    /// policy does. A skill whose retries failed in the record is then not chosen again and
    /// again, and one whose retries worked still is. At most 16; 0 turns it off. Retry
    /// values are greedy values: with `greedy_prior_count` 0 there are none
    /// ([`FunnelParams::retry_levels`]). Our choice: 1 (docs/DECISIONS.md, section 26).
    /// Builds before every field was written left it out when 0: such a file reads it as 0
    /// ([`crate::migrate`]).
    pub greedy_retry_values: usize,
}

// Read after taking out the fields of RETIRED_FUNNEL_FIELDS (any subset of the others).
crate::serde_with_retired!(FunnelParams, "FunnelParams", RETIRED_FUNNEL_FIELDS);

/// The largest `FunnelParams::greedy_retry_values`.
pub(crate) const MAX_RETRY_VALUES: usize = 16;

impl Default for FunnelParams {
    fn default() -> Self {
        Self {
            eps_s: 2.0,
            eps_phi: 0.05,
            min_samples: 3,
            use_contact_modes: true,
            mode_distance_weight: 1.0,
            cov_floor_pose: 0.1,
            cov_floor_mode: 0.01,
            gamma: 0.95,
            alpha: 0.5,
            tolerance: 1e-6,
            max_sweeps: 10_000,
            q_update: QUpdate::TargetAverage,
            gate: SkillGate::Region,
            novelty: true,
            novelty_quantile: 0.999,
            novelty_var_pose: 1.0,
            novelty_var_mode: 0.01,
            temperature: 1.0,
            greedy_prior_count: 1.0,
            greedy_retry_values: 1,
        }
    }
}

/// Chained setters `fn field(self, value) -> Self` for a plain params struct (used by this
/// crate's and `recovery`'s params types), each documented "Sets `field`.".
#[doc(hidden)]
#[macro_export]
macro_rules! builder_setters {
    ($target:ty { $($name:ident : $ty:ty),* $(,)? }) => {
        impl $target {
            $(
                #[doc = concat!("Sets `", stringify!($name), "`.")]
                #[must_use]
                pub fn $name(mut self, value: $ty) -> Self {
                    self.$name = value;
                    self
                }
            )*
        }
    };
}

builder_setters! { FunnelParams {
    eps_s: f64, eps_phi: f64, min_samples: usize, use_contact_modes: bool,
    mode_distance_weight: f64, cov_floor_pose: f64, cov_floor_mode: f64, gamma: f64,
    alpha: f64, tolerance: f64, max_sweeps: usize, q_update: QUpdate, gate: SkillGate,
    novelty: bool, novelty_quantile: f64, novelty_var_pose: f64, novelty_var_mode: f64,
    temperature: f64, greedy_prior_count: f64, greedy_retry_values: usize,
}}

/// `Ok` where `ok`, else [`FunnelError::InvalidParam`] for `field` at `value`.
fn ensure(
    ok: bool,
    field: &'static str,
    value: impl std::fmt::Display,
    reason: &'static str,
) -> Result<(), FunnelError> {
    if ok {
        return Ok(());
    }
    let value = value.to_string();
    Err(FunnelError::InvalidParam {
        field,
        value,
        reason,
    })
}

fn positive(field: &'static str, v: f64) -> Result<(), FunnelError> {
    ensure(v.is_finite() && v > 0.0, field, v, "must be finite and > 0")
}

fn non_negative(field: &'static str, v: f64) -> Result<(), FunnelError> {
    let ok = v.is_finite() && v >= 0.0;
    ensure(ok, field, v, "must be finite and >= 0")
}

fn open_unit(field: &'static str, v: f64) -> Result<(), FunnelError> {
    ensure(v > 0.0 && v < 1.0, field, v, "must lie in (0, 1)")
}

impl FunnelParams {
    /// Validates every field and returns the checked configuration.
    pub fn check(self) -> Result<FunnelConfig, FunnelError> {
        positive("eps_s", self.eps_s)?;
        positive("eps_phi", self.eps_phi)?;
        ensure(self.min_samples != 0, "min_samples", 0, "must be >= 1")?;
        non_negative("mode_distance_weight", self.mode_distance_weight)?;
        positive("cov_floor_pose", self.cov_floor_pose)?;
        positive("cov_floor_mode", self.cov_floor_mode)?;
        let (g, a) = (self.gamma, self.alpha);
        ensure((0.0..1.0).contains(&g), "gamma", g, "must lie in [0, 1)")?;
        ensure(a > 0.0 && a <= 1.0, "alpha", a, "must lie in (0, 1]")?;
        positive("tolerance", self.tolerance)?;
        ensure(self.max_sweeps != 0, "max_sweeps", 0, "must be >= 1")?;
        open_unit("novelty_quantile", self.novelty_quantile)?;
        positive("novelty_var_pose", self.novelty_var_pose)?;
        positive("novelty_var_mode", self.novelty_var_mode)?;
        positive("temperature", self.temperature)?;
        non_negative("greedy_prior_count", self.greedy_prior_count)?;
        let n = self.greedy_retry_values;
        let ok = n <= MAX_RETRY_VALUES;
        ensure(ok, "greedy_retry_values", n, "must be at most 16")?;
        Ok(FunnelConfig(self))
    }

    /// The retry values the fit and the greedy policy use: `greedy_retry_values`, or 0 (a
    /// retry valued like a first try) with `greedy_prior_count` 0, which fits no greedy
    /// values at all.
    pub fn retry_levels(&self) -> usize {
        if self.greedy_prior_count > 0.0 {
            self.greedy_retry_values
        } else {
            0
        }
    }
}

/// Checked hyperparameters. Obtained only through [`FunnelParams::check`] (also when
/// deserialised), so an invalid value can never reach the algorithms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(try_from = "FunnelParams", into = "FunnelParams")]
pub struct FunnelConfig(FunnelParams);

impl TryFrom<FunnelParams> for FunnelConfig {
    type Error = FunnelError;
    fn try_from(p: FunnelParams) -> Result<Self, FunnelError> {
        p.check()
    }
}

impl From<FunnelConfig> for FunnelParams {
    fn from(c: FunnelConfig) -> Self {
        c.0
    }
}

impl FunnelConfig {
    /// The checked values, read-only.
    pub fn params(&self) -> &FunnelParams {
        &self.0
    }
}

impl std::ops::Deref for FunnelConfig {
    type Target = FunnelParams;
    fn deref(&self) -> &FunnelParams {
        &self.0
    }
}
