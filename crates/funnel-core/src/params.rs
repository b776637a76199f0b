//! Hyperparameters: [`FunnelParams`] (plain data, serde, paper defaults) is checked into a
//! [`FunnelConfig`] (private fields), the only type the algorithms accept.

use serde::{Deserialize, Serialize};

use crate::FunnelError;
use crate::migrate::Scalar;

/// Form of the Q update swept over all experiences (docs/DECISIONS.md, section 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum QUpdate {
    /// The paper's rule applied one experience at a time with constant `alpha`, in order.
    /// Does not settle when rewards within a funnel differ; available for comparison.
    PerSample,
    /// Batch gradient: every `q_i` moved by `alpha` times the weighted sum of TD errors.
    /// Stable only for `alpha` below about 1 / (the largest total weight of a funnel), which
    /// depends on the data: with the default `alpha = 0.5` it diverged in every run of the
    /// toy task (`docs/DECISIONS.md`, reported as [`crate::FunnelError::QDiverged`]).
    BatchGradient,
    /// Batch averaging of TD errors: every `q_i` moved by `alpha` times the weight-averaged
    /// TD error of the experiences it explains. Solves the regression of the paper's rule;
    /// with strongly overlapping funnels it can run away (values of 1e100 on the Drawer
    /// without contact modes, docs/DECISIONS.md).
    BatchAverage,
    /// Averaging of TD targets (default): every `q_i` moved by `alpha` towards the
    /// weight-averaged target `r_t + gamma max Q(z'_t, .)` of the experiences it explains.
    /// `Q` is a convex combination of the `q_i`, so this is value iteration with an averager,
    /// a `gamma`-contraction: it always converges, to values between the smallest and the
    /// largest discounted return. Equal to `BatchAverage` where funnels do not overlap.
    TargetAverage,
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

/// How the pessimistic greedy values of `FunnelParams::greedy_prior_count` are formed
/// (docs/DECISIONS.md, section 19).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum GreedyPrior {
    /// The pseudo-experiences join every funnel's average of targets in a second
    /// value iteration, so a funnel's pessimistic value bootstraps from its successors'
    /// pessimistic values and the pull towards failure compounds along a chain of funnels.
    Chain,
    /// Each funnel's mean value `q_i` is shrunk once: `(W_i q_i + c v) / (W_i + c)`, with `W_i`
    /// the funnel's total input weight, `c` the count and `v` the lowest possible value. The
    /// successors' values stay the means.
    Once,
    /// Each funnel's greedy value is the input-weighted mean of the discounted returns its
    /// experiences realised (as in [`GreedyCap::RealisedReturns`]), shrunk once:
    /// `(W_i g_i + c v) / (W_i + c)`, where an episode that ended without the goal or was cut
    /// off bootstraps from these greedy values themselves (a fixed point). What followed a
    /// skill in its episodes replaces the bootstrap from its successors, so a long path is
    /// charged once per episode, not at every step, and thinly sampled lucky successors
    /// cannot lift it (no max over successor values inside an episode)
    /// (docs/DECISIONS.md, section 21).
    Returns,
    /// As `Returns`, but a recorded episode is followed only while its next skill is the
    /// greedy one under these values; where it took another, its return bootstraps from the
    /// best greedy value at that state (Watkins' cut of the return, Sutton and Barto 2018,
    /// section 12.10). The values are then the greedy policy's own: a skill the training
    /// softmax tried again and again before escaping with another one is not credited with
    /// the escape the greedy policy would never take (docs/DECISIONS.md, section 22). Default.
    #[default]
    GreedyReturns,
    /// As `GreedyReturns`, and where a followed return ends by bootstrapping into the same
    /// funnel again (the greedy policy would repeat the skill in place, from the region it
    /// started in, and the record does not show what that repeat does), the repeat is
    /// presumed to fail: the step's return is its reward plus `gamma` times the prior's value
    /// `v`, not the loop's own value. Not the default: where the record holds no retries
    /// (the demonstration), every skill that sometimes ends in its own region is condemned,
    /// though retrying it works (docs/DECISIONS.md, section 23).
    RepeatsFail,
}

impl GreedyPrior {
    /// Whether the rule forms the greedy values from realised returns (`Returns`,
    /// `GreedyReturns`, `RepeatsFail`).
    pub fn from_returns(self) -> bool {
        matches!(
            self,
            Self::Returns | Self::GreedyReturns | Self::RepeatsFail
        )
    }
}

/// A bound on the greedy values from what the experiences realised
/// (`FunnelParams::greedy_cap`, docs/DECISIONS.md, section 20).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum GreedyCap {
    /// Default: the greedy values are the fitted (pessimistic) values.
    #[default]
    None,
    /// A funnel's greedy value is at most the input-weighted mean of the discounted returns
    /// its experiences realised in their episodes (`G_t = r_t + gamma G_{t+1}`, ending in the
    /// fitted target where an episode ended or was cut off). A skill whose fitted value
    /// bootstraps from successors that look better than what followed it (a state the model
    /// cannot tell from a good one) is valued by what happened instead.
    RealisedReturns,
}

/// Hyperparameters of funnel learning and value fitting.
///
/// Plain data with the paper's defaults (Sec. III-B, IV); deserialisable from RON with any
/// subset of fields. Call [`FunnelParams::check`] to get a usable [`FunnelConfig`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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
    /// Whether experiences that ended on the time limit bootstrap (their state is not a goal).
    /// Our choice: true, a timeout is not a terminal state of the MDP.
    pub bootstrap_timeouts: bool,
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
    /// Funnel weights below this are dropped when precomputing the weight matrix.
    pub weight_floor: f64,
    /// Softmax temperature of the policy. Paper: 1.
    pub temperature: f64,
    /// Pessimistic greedy values: the number of pseudo-experiences, each with the lowest
    /// possible value (the worst reward seen, forever), that join every funnel's average of
    /// targets in a second value iteration whose values only [`crate::FunnelModel::greedy`]
    /// uses. A funnel with few experiences is pulled far towards failure, one with many
    /// hardly moves, so the greedy policy does not switch to a skill on the strength of a
    /// few lucky samples. 0 is the paper's greedy policy on `q`. Our choice: 1
    /// (docs/DECISIONS.md section 16).
    pub greedy_prior_count: f64,
    /// How those pessimistic values are formed. Our choice: `GreedyReturns` (sections 19-23).
    pub greedy_prior: GreedyPrior,
    /// A bound on the greedy values from the returns the experiences realised. Our choice:
    /// `None` (section 20). Left out of a written model or configuration when `None`.
    #[serde(skip_serializing_if = "is_no_cap")]
    pub greedy_cap: GreedyCap,
    /// Lower-confidence greedy values: with a `greedy_prior_count` above 0 and the rules from
    /// realised returns
    /// ([`GreedyPrior::Returns`], [`GreedyPrior::GreedyReturns`], [`GreedyPrior::RepeatsFail`]),
    /// each funnel's shrunk value is lowered by this many standard errors of its experiences'
    /// returns, `kappa sd_i / sqrt(W_i + c)` (the input-weighted spread of the returns, `W_i`
    /// the funnel's input weight, `c` the prior's count), inside the fixed point. A skill whose
    /// outcomes vary does not become greedy on a mean that is no better than its noise.
    /// 0 turns it off. Our choice: 0 (docs/DECISIONS.md, section 25). Left out of a written
    /// model or configuration when 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub greedy_spread_penalty: f64,
    /// How the greedy values from realised returns end an episode cut off by the time limit:
    /// bootstrapping like the mean values (`Bootstrap`), or at the prior's floor, a failure
    /// (`Fail`; needs a rule from realised returns). Our choice: `Bootstrap`
    /// (docs/DECISIONS.md, section 25). Left out of a written model or configuration when
    /// `Bootstrap`.
    #[serde(skip_serializing_if = "is_bootstrap")]
    pub greedy_timeouts: GreedyTimeouts,
    /// Retry values per funnel, for a greedy policy that remembers what its episode
    /// executed: with `n` above 0, a funnel executed for the `k`-th time in an episode (`k`
    /// from 2) is valued by its retry value `min(k - 1, n)`, fitted on the experiences that
    /// executed it for the `k`-th time (`n`: and later) in their episode, by their most
    /// weighted input, and shrunk towards the value one try earlier by the prior's count (a
    /// funnel never retried in the record keeps its first-try value). The first-try value
    /// comes from the first executions alone, and a return that bootstraps values each
    /// funnel by the tries its episode has made so far, as the greedy policy does
    /// ([`crate::FunnelModel::greedy_after`]). A skill whose retries failed in the record is
    /// then not chosen again and again, and one whose retries worked still is. At most 16;
    /// 0 turns it off. It takes effect under `Returns` or `GreedyReturns` with a
    /// `greedy_prior_count` above 0 and no spread penalty, and every other rule values a
    /// retry like a first try ([`FunnelParams::retry_levels`]). Our choice: 1
    /// (docs/DECISIONS.md, section 26). Always written: a file a program wrote without it
    /// comes from a build that left it out when 0, and reads as 0
    /// ([`set_written_fields`]).
    pub greedy_retry_values: usize,
    /// A timeout as a failure in the learner's objective: an experience cut off by the time
    /// limit does not bootstrap, and its target is its reward plus `gamma` times the floor
    /// `v = min(0, worst reward) / (1 - gamma)` (the worst reward forever), in the mean
    /// values `q` the training policy ranks and in every greedy value (then
    /// `greedy_timeouts` has nothing left to do). Needs `bootstrap_timeouts`. Our choice:
    /// false (docs/DECISIONS.md, section 27). Always written: a file a program wrote without
    /// it comes from a build before it, which had no such option, and reads as false
    /// ([`set_written_fields`]).
    pub fail_timeouts: bool,
}

/// How the greedy values end a timed-out episode (`FunnelParams::greedy_timeouts`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum GreedyTimeouts {
    /// Bootstrap from the greedy value at the state where time ran out. Default.
    #[default]
    Bootstrap,
    /// End at the prior's floor: the episode failed.
    Fail,
}

/// The largest `FunnelParams::greedy_retry_values`.
const MAX_RETRY_VALUES: usize = 16;

/// The name of `FunnelParams::greedy_retry_values` in files.
pub const RETRY_VALUES_FIELD: &str = "greedy_retry_values";

/// `greedy_retry_values` as a file a program wrote gives it (a model file, a run state, a
/// results folder's experiment), taken out of its parameters unparsed: this build always
/// writes it, and the builds before it left it out when 0 (their default), so a file without
/// it ran with 0. A configuration a person writes is read as written, with the default (1)
/// where it is left out.
///
/// # Errors
/// A value that is not a whole number from 0 to 16, said with the field's name.
fn written_retry_values(taken: Option<Scalar>) -> Result<usize, String> {
    taken.map_or(Ok(0), |v| v.whole(RETRY_VALUES_FIELD, MAX_RETRY_VALUES))
}

/// The name of `FunnelParams::fail_timeouts` in files.
pub const FAIL_TIMEOUTS_FIELD: &str = "fail_timeouts";

/// The fields of [`FunnelParams`] whose absence from a file a program wrote means the value
/// of the builds before them, not today's default: [`RETRY_VALUES_FIELD`] and
/// [`FAIL_TIMEOUTS_FIELD`]. Readers of such files take them out unparsed
/// ([`crate::migrate::take_fields`]) and give them to [`set_written_fields`].
pub const WRITTEN_FIELDS: [&str; 2] = [RETRY_VALUES_FIELD, FAIL_TIMEOUTS_FIELD];

/// Sets the fields of [`WRITTEN_FIELDS`] in `params` from those taken out of a file a program
/// wrote (other names in `taken` are left alone): `greedy_retry_values` 0 where the file
/// leaves it out (the builds before this one left it out when 0), `fail_timeouts` false
/// where the file leaves it out (the builds before it had no such option). This build always
/// writes both.
///
/// # Errors
/// A value of the wrong kind or range, said with the field's name.
pub fn set_written_fields(
    params: &mut FunnelParams,
    taken: &[(&'static str, Scalar)],
) -> Result<(), String> {
    let find = |field: &str| taken.iter().find(|(k, _)| *k == field).map(|(_, v)| *v);
    params.greedy_retry_values = written_retry_values(find(RETRY_VALUES_FIELD))?;
    params.fail_timeouts = match find(FAIL_TIMEOUTS_FIELD) {
        Some(v) => v.boolean(FAIL_TIMEOUTS_FIELD)?,
        None => false,
    };
    Ok(())
}

fn is_bootstrap(t: &GreedyTimeouts) -> bool {
    *t == GreedyTimeouts::Bootstrap
}

fn is_no_cap(c: &GreedyCap) -> bool {
    *c == GreedyCap::None
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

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
            bootstrap_timeouts: true,
            gate: SkillGate::Region,
            novelty: true,
            novelty_quantile: 0.999,
            novelty_var_pose: 1.0,
            novelty_var_mode: 0.01,
            weight_floor: 1e-9,
            temperature: 1.0,
            greedy_prior_count: 1.0,
            greedy_prior: GreedyPrior::GreedyReturns,
            greedy_cap: GreedyCap::None,
            greedy_spread_penalty: 0.0,
            greedy_timeouts: GreedyTimeouts::Bootstrap,
            greedy_retry_values: 1,
            fail_timeouts: false,
        }
    }
}

/// Chained setters `fn field(self, value) -> Self` for a plain params struct (used by this
/// crate's and `recovery`'s params types).
#[doc(hidden)]
#[macro_export]
macro_rules! builder_setters {
    ($target:ty { $($(#[$doc:meta])* $name:ident : $ty:ty),* $(,)? }) => {
        impl $target {
            $(
                $(#[$doc])*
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
    /// Sets `eps_s`.
    eps_s: f64,
    /// Sets `eps_phi`.
    eps_phi: f64,
    /// Sets `min_samples`.
    min_samples: usize,
    /// Sets `use_contact_modes`.
    use_contact_modes: bool,
    /// Sets `mode_distance_weight`.
    mode_distance_weight: f64,
    /// Sets `cov_floor_pose`.
    cov_floor_pose: f64,
    /// Sets `cov_floor_mode`.
    cov_floor_mode: f64,
    /// Sets `gamma`.
    gamma: f64,
    /// Sets `alpha`.
    alpha: f64,
    /// Sets `tolerance`.
    tolerance: f64,
    /// Sets `max_sweeps`.
    max_sweeps: usize,
    /// Sets `q_update`.
    q_update: QUpdate,
    /// Sets `bootstrap_timeouts`.
    bootstrap_timeouts: bool,
    /// Sets `gate`.
    gate: SkillGate,
    /// Sets `novelty`.
    novelty: bool,
    /// Sets `novelty_quantile`.
    novelty_quantile: f64,
    /// Sets `novelty_var_pose`.
    novelty_var_pose: f64,
    /// Sets `novelty_var_mode`.
    novelty_var_mode: f64,
    /// Sets `weight_floor`.
    weight_floor: f64,
    /// Sets `temperature`.
    temperature: f64,
    /// Sets `greedy_prior_count`.
    greedy_prior_count: f64,
    /// Sets `greedy_prior`.
    greedy_prior: GreedyPrior,
    /// Sets `greedy_cap`.
    greedy_cap: GreedyCap,
    /// Sets `greedy_spread_penalty`.
    greedy_spread_penalty: f64,
    /// Sets `greedy_timeouts`.
    greedy_timeouts: GreedyTimeouts,
    /// Sets `greedy_retry_values`.
    greedy_retry_values: usize,
    /// Sets `fail_timeouts`.
    fail_timeouts: bool,
}}

fn invalid(
    field: &'static str,
    value: impl std::fmt::Display,
    reason: &'static str,
) -> FunnelError {
    FunnelError::InvalidParam {
        field,
        value: value.to_string(),
        reason,
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), FunnelError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "must be finite and > 0"))
    }
}

fn open_unit(field: &'static str, v: f64) -> Result<(), FunnelError> {
    if v > 0.0 && v < 1.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "must lie in (0, 1)"))
    }
}

impl FunnelParams {
    /// Validates every field and returns the checked configuration.
    pub fn check(self) -> Result<FunnelConfig, FunnelError> {
        positive("eps_s", self.eps_s)?;
        positive("eps_phi", self.eps_phi)?;
        if self.min_samples == 0 {
            return Err(invalid("min_samples", 0, "must be >= 1"));
        }
        if !(self.mode_distance_weight.is_finite() && self.mode_distance_weight >= 0.0) {
            return Err(invalid(
                "mode_distance_weight",
                self.mode_distance_weight,
                "must be finite and >= 0",
            ));
        }
        positive("cov_floor_pose", self.cov_floor_pose)?;
        positive("cov_floor_mode", self.cov_floor_mode)?;
        if !(self.gamma >= 0.0 && self.gamma < 1.0) {
            return Err(invalid("gamma", self.gamma, "must lie in [0, 1)"));
        }
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(invalid("alpha", self.alpha, "must lie in (0, 1]"));
        }
        positive("tolerance", self.tolerance)?;
        if self.max_sweeps == 0 {
            return Err(invalid("max_sweeps", 0, "must be >= 1"));
        }
        open_unit("novelty_quantile", self.novelty_quantile)?;
        positive("novelty_var_pose", self.novelty_var_pose)?;
        positive("novelty_var_mode", self.novelty_var_mode)?;
        if !(self.weight_floor >= 0.0 && self.weight_floor < 1e-2) {
            return Err(invalid(
                "weight_floor",
                self.weight_floor,
                "must lie in [0, 0.01)",
            ));
        }
        positive("temperature", self.temperature)?;
        if self.fail_timeouts && !self.bootstrap_timeouts {
            return Err(invalid(
                "fail_timeouts",
                true,
                "needs bootstrap_timeouts true (false ends a timeout at 0, not at the floor)",
            ));
        }
        if !(self.greedy_prior_count.is_finite() && self.greedy_prior_count >= 0.0) {
            return Err(invalid(
                "greedy_prior_count",
                self.greedy_prior_count,
                "must be finite and >= 0",
            ));
        }
        self.check_return_options()?;
        Ok(FunnelConfig(self))
    }

    /// `greedy_spread_penalty` and `greedy_timeouts`, which only the rules from realised
    /// returns take, and `greedy_retry_values`.
    fn check_return_options(&self) -> Result<(), FunnelError> {
        let kappa = self.greedy_spread_penalty;
        if !(kappa.is_finite() && kappa >= 0.0) {
            return Err(invalid(
                "greedy_spread_penalty",
                kappa,
                "must be finite and >= 0",
            ));
        }
        let from_returns = self.greedy_prior.from_returns();
        const RULES: &str = "applies only with greedy_prior Returns, GreedyReturns or RepeatsFail";
        if kappa > 0.0 && !from_returns {
            return Err(invalid("greedy_spread_penalty", kappa, RULES));
        }
        if self.greedy_timeouts == GreedyTimeouts::Fail && !from_returns {
            return Err(invalid("greedy_timeouts", "Fail", RULES));
        }
        let n = self.greedy_retry_values;
        if n > MAX_RETRY_VALUES {
            return Err(invalid("greedy_retry_values", n, "must be at most 16"));
        }
        Ok(())
    }

    /// The retry values the fit and the greedy policy use: `greedy_retry_values` under
    /// `Returns` or `GreedyReturns` with a `greedy_prior_count` above 0 and no spread
    /// penalty, and 0 (a retry valued like a first try) under every other rule.
    pub fn retry_levels(&self) -> usize {
        let rule_takes_it = matches!(
            self.greedy_prior,
            GreedyPrior::Returns | GreedyPrior::GreedyReturns
        );
        if rule_takes_it && self.greedy_prior_count > 0.0 && self.greedy_spread_penalty == 0.0 {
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
