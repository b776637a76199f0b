//! The run configuration: [`TrainerParams`] (plain data, serde, defaults) is checked into a
//! [`TrainerConfig`], the only type the [`crate::Trainer`] accepts.

use funnel_core::migrate::{Key, Retired, Scalar, Within, take_fields};
use funnel_core::{FunnelConfig, FunnelParams};
use serde::{Deserialize, Deserializer, Serialize};

use crate::RecoveryError;

/// Everything a run needs, with defaults. Deserialisable from RON with any subset of fields;
/// call [`TrainerParams::check`] to get a usable [`TrainerConfig`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct TrainerParams {
    /// Model and value hyperparameters (`temperature`, `gamma`, `gate`, `novelty`,
    /// `q_update`, ...). A configuration that still gives `successor_threshold` or `p_gen`
    /// here is refused with an error that says they are trainer parameters now.
    #[serde(deserialize_with = "funnel_without_moved")]
    pub funnel: FunnelParams,
    /// Seed of the run; every random stream is derived from it (per phase and episode).
    pub seed: u64,
    /// `N`: episodes executing the demonstrated sequence before the first model. Not given
    /// by the paper; our choice 50 (docs/DECISIONS.md, section 11).
    pub exploration_episodes: usize,
    /// Training episodes with the softmax policy and skill generation. Paper: 40 / 100 / 100.
    pub training_episodes: usize,
    /// `K`: a checkpoint every this many training episodes (plus one right after the initial
    /// model, and one at the end if the count is not a multiple). Paper: 25.
    pub checkpoint_every: usize,
    /// `M`: frozen evaluation episodes per checkpoint. Paper: 100.
    pub evaluation_episodes: usize,
    /// Also evaluate the demonstrated sequence on the same `M` evaluation episodes.
    pub evaluate_demonstration: bool,
    /// Safety cap on skills per policy episode (the environment's time limit normally ends
    /// it first); an episode that reaches it ends as a failure, its last experience marked
    /// as a timeout.
    pub max_steps: usize,
    /// Successor threshold `h` of the successor relation: skill `a` moves from region `i` to
    /// `j` when `P(j | i, a) > h`. Paper: 0.1.
    pub successor_threshold: f64,
    /// Probability per skill selection in a training episode of generating a recovery skill.
    /// Paper: 0.1.
    pub p_gen: f64,
    /// When the heuristic proposes a skill whose goal lies within this distance (pose units,
    /// cm) of an existing skill's goal with the same gripper command, that skill is executed
    /// instead of adding a copy. `None` is the paper's literal rule: every proposal becomes a
    /// new skill. Default 0.5 cm, half the 1 cm action noise (docs/DECISIONS.md: literal
    /// libraries held up to 7 copies of one goal, each with a few noisy samples).
    pub reuse_radius: Option<f64>,
    /// `V`: validation episodes per checkpoint. With `V > 0`, every checkpoint runs the newly
    /// fitted model's evaluation policy on `V` episodes of a stream of their own (never the
    /// evaluation's), and deploys it when it succeeds in at least as many of them as the
    /// model deployed so far did; otherwise the checkpoint keeps (and evaluates) that model.
    /// More experience then cannot make the deployed policy worse beyond the validation's
    /// noise. `0` is the paper's rule: every checkpoint deploys its newest model. Validation
    /// episodes are not training data (docs/DECISIONS.md, section 28).
    pub validation_episodes: usize,
}

impl Default for TrainerParams {
    fn default() -> Self {
        Self {
            funnel: FunnelParams::default(),
            seed: 0,
            exploration_episodes: 50,
            training_episodes: 100,
            checkpoint_every: 25,
            evaluation_episodes: 100,
            evaluate_demonstration: true,
            max_steps: 200,
            successor_threshold: 0.1,
            p_gen: 0.1,
            reuse_radius: Some(0.5),
            validation_episodes: 50,
        }
    }
}

funnel_core::builder_setters! { TrainerParams {
    funnel: FunnelParams, seed: u64, exploration_episodes: usize, training_episodes: usize,
    checkpoint_every: usize, evaluation_episodes: usize, evaluate_demonstration: bool,
    max_steps: usize, successor_threshold: f64, p_gen: f64, reuse_radius: Option<f64>,
    validation_episodes: usize,
}}

/// The fields older builds kept in [`TrainerParams::funnel`] (as `FunnelParams` fields).
pub const MOVED_FROM_FUNNEL: &[Key] = &[Key::scalar("successor_threshold"), Key::scalar("p_gen")];

/// The fields of [`TrainerParams`] that were measured, not adopted and removed. A file may
/// hold them with the value the trainer now always uses; any other value is refused
/// ([`funnel_core::migrate::Retired::check`]).
pub const RETIRED_TRAINER_FIELDS: [Retired; 5] = [
    Retired::word("evaluation_policy", &["Greedy", "Softmax"], "section 9"),
    Retired::word("training_selection", &["Gated", "AllSkills"], "section 12"),
    Retired::word(
        "candidate_filter",
        &["Discounted", "Improving"],
        "section 6",
    ),
    Retired::word(
        "successor_weighting",
        &["Responsibility", "Literal"],
        "section 8",
    ),
    Retired::scalar("greedy_repeat_limit", Scalar::Nothing, "sections 18 and 24"),
];

// Read as a person writes it (any subset of fields) after taking out the fields of
// RETIRED_TRAINER_FIELDS.
funnel_core::serde_with_retired!(TrainerParams, "", RETIRED_TRAINER_FIELDS);

/// Reads [`FunnelParams`] as a person writes them ([`TrainerParams::funnel`], or a funnel
/// configuration file on its own), refusing the fields of [`MOVED_FROM_FUNNEL`] with
/// [`moved_message`]. For `#[serde(deserialize_with = ...)]`.
///
/// # Errors
/// The deserialiser's errors, and a custom error naming the new place of a moved field.
pub fn funnel_without_moved<'de, D: Deserializer<'de>>(d: D) -> Result<FunnelParams, D::Error> {
    let (funnel, moved) = take_fields(d, "", Within::Top, MOVED_FROM_FUNNEL)?;
    match moved.first() {
        None => Ok(funnel),
        Some((field, _)) => Err(serde::de::Error::custom(moved_message(field))),
    }
}

/// What to do about `funnel.FIELD` for a field of [`MOVED_FROM_FUNNEL`].
pub fn moved_message(field: &str) -> String {
    format!(
        "`funnel.{field}`: `{field}` is no longer a funnel parameter; it is at the top level \
         of the trainer parameters now (write `{field}: ...` next to `funnel`, not inside it)"
    )
}

fn invalid(field: &'static str, value: impl ToString, reason: &'static str) -> RecoveryError {
    RecoveryError::InvalidParam {
        field,
        value: value.to_string(),
        reason,
    }
}

/// The largest episode count and `max_steps`: a million episodes is weeks of a simulator and
/// years of a robot, so a larger count is a mistake (and would run for ever).
pub const MAX_COUNT: usize = 1_000_000;

fn count_in_range(field: &'static str, v: usize, least: usize) -> Result<(), RecoveryError> {
    match (v < least, v > MAX_COUNT) {
        (true, _) => Err(invalid(field, v, "must be >= 1")),
        (_, true) => Err(invalid(field, v, "must be at most 1000000")),
        _ => Ok(()),
    }
}

impl TrainerParams {
    /// Validates every field (the funnel parameters through [`FunnelParams::check`]) and
    /// returns the checked configuration.
    pub fn check(self) -> Result<TrainerConfig, RecoveryError> {
        let funnel = self.funnel.clone().check()?;
        let counts = [
            ("exploration_episodes", self.exploration_episodes, 1),
            ("training_episodes", self.training_episodes, 0),
            ("checkpoint_every", self.checkpoint_every, 1),
            ("evaluation_episodes", self.evaluation_episodes, 1),
            ("validation_episodes", self.validation_episodes, 0),
            ("max_steps", self.max_steps, 1),
        ];
        for (field, n, least) in counts {
            count_in_range(field, n, least)?;
        }
        let h = self.successor_threshold;
        if !(h > 0.0 && h < 1.0) {
            return Err(invalid("successor_threshold", h, "must lie in (0, 1)"));
        }
        if !(0.0..=1.0).contains(&self.p_gen) {
            return Err(invalid("p_gen", self.p_gen, "must lie in [0, 1]"));
        }
        if let Some(r) = self.reuse_radius
            && !(r.is_finite() && r >= 0.0)
        {
            let reason = "must be finite and >= 0 (or None)";
            return Err(invalid("reuse_radius", r, reason));
        }
        Ok(TrainerConfig {
            params: self,
            funnel,
        })
    }
}

/// Checked run configuration. Obtained only through [`TrainerParams::check`] (also when
/// deserialised), so an invalid value never reaches the loop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TrainerParams", into = "TrainerParams")]
pub struct TrainerConfig {
    params: TrainerParams,
    funnel: FunnelConfig,
}

impl TryFrom<TrainerParams> for TrainerConfig {
    type Error = RecoveryError;
    fn try_from(p: TrainerParams) -> Result<Self, RecoveryError> {
        p.check()
    }
}

impl From<TrainerConfig> for TrainerParams {
    fn from(c: TrainerConfig) -> Self {
        c.params
    }
}

impl TrainerConfig {
    /// The checked values, read-only.
    pub fn params(&self) -> &TrainerParams {
        &self.params
    }

    /// The checked funnel configuration.
    pub fn funnel(&self) -> &FunnelConfig {
        &self.funnel
    }

    /// Number of checkpoints a complete run evaluates.
    pub fn checkpoints(&self) -> usize {
        self.checkpoints_after(self.params.training_episodes)
    }

    /// Units of work a complete run takes (every [`crate::Step`] but `Done`): the exploration
    /// episodes, the initial fit, the demonstration's evaluation (with
    /// `evaluate_demonstration`), the checkpoints' evaluations and the training episodes.
    /// [`crate::Trainer::steps_done`] counts the same units.
    pub fn total_steps(&self) -> usize {
        let p = &self.params;
        p.exploration_episodes
            + 1
            + usize::from(p.evaluate_demonstration)
            + self.checkpoints()
            + p.training_episodes
    }

    /// Checkpoints due once `trained` training episodes are done: one after the initial
    /// model, one every `checkpoint_every` episodes, and one at the end of training if the
    /// count is not a multiple of `checkpoint_every`.
    pub fn checkpoints_after(&self, trained: usize) -> usize {
        let p = &self.params;
        let trained = trained.min(p.training_episodes);
        let mut n = 1 + trained / p.checkpoint_every;
        if trained == p.training_episodes && !trained.is_multiple_of(p.checkpoint_every) {
            n += 1;
        }
        n
    }

    /// Training episodes done when checkpoint `index` is evaluated.
    pub fn checkpoint_episodes(&self, index: usize) -> usize {
        (index * self.params.checkpoint_every).min(self.params.training_episodes)
    }
}

impl std::ops::Deref for TrainerConfig {
    type Target = TrainerParams;
    fn deref(&self) -> &TrainerParams {
        &self.params
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(p: TrainerParams) -> &'static str {
        match p.check() {
            Err(RecoveryError::InvalidParam { field, .. }) => field,
            Err(RecoveryError::Model(funnel_core::FunnelError::InvalidParam { field, .. })) => {
                field
            }
            other => panic!("expected an invalid parameter, got {other:?}"),
        }
    }

    #[test]
    fn each_rule_names_its_field() {
        let d = TrainerParams::default;
        assert_eq!(
            field_of(d().exploration_episodes(0)),
            "exploration_episodes"
        );
        assert_eq!(field_of(d().checkpoint_every(0)), "checkpoint_every");
        assert_eq!(field_of(d().evaluation_episodes(0)), "evaluation_episodes");
        assert_eq!(field_of(d().max_steps(0)), "max_steps");
        for (p, field) in [
            (
                d().exploration_episodes(MAX_COUNT + 1),
                "exploration_episodes",
            ),
            (d().training_episodes(usize::MAX), "training_episodes"),
            (
                d().evaluation_episodes(MAX_COUNT + 1),
                "evaluation_episodes",
            ),
            (
                d().validation_episodes(1_000_000_000_000),
                "validation_episodes",
            ),
            (d().max_steps(MAX_COUNT + 1), "max_steps"),
        ] {
            assert_eq!(field_of(p), field);
        }
        assert!(d().validation_episodes(MAX_COUNT).check().is_ok());
        assert_eq!(field_of(d().reuse_radius(Some(-1.0))), "reuse_radius");
        assert_eq!(field_of(d().reuse_radius(Some(f64::NAN))), "reuse_radius");
        assert_eq!(field_of(d().p_gen(1.5)), "p_gen");
        assert_eq!(field_of(d().p_gen(f64::NAN)), "p_gen");
        assert_eq!(
            field_of(d().successor_threshold(0.0)),
            "successor_threshold"
        );
        assert_eq!(
            field_of(d().successor_threshold(1.0)),
            "successor_threshold"
        );
        assert_eq!(
            field_of(d().funnel(FunnelParams::default().gamma(1.5))),
            "gamma"
        );
    }

    #[test]
    fn config_file_cannot_skip_validation() {
        let ok: TrainerConfig = ron::from_str("(training_episodes: 40)").unwrap();
        assert_eq!(ok.training_episodes, 40);
        assert_eq!(ok.checkpoint_every, 25);
        assert!(ron::from_str::<TrainerConfig>("(checkpoint_every: 0)").is_err());
        assert!(ron::from_str::<TrainerConfig>("(funnel: (gamma: 1.5))").is_err());
        assert!(ron::from_str::<TrainerConfig>("(no_such_field: 1)").is_err());
    }

    #[test]
    fn defaults_are_the_papers() {
        let d = TrainerParams::default();
        assert_eq!((d.successor_threshold, d.p_gen), (0.1, 0.1));
    }

    #[test]
    fn a_configuration_with_the_old_place_names_the_new_one() {
        for field in MOVED_FROM_FUNNEL.iter().map(|k| k.name) {
            let text = format!("(funnel: (gamma: 0.9, {field}: 0.2))");
            let err = ron::from_str::<TrainerParams>(&text)
                .unwrap_err()
                .to_string();
            assert!(err.contains(&moved_message(field)), "{err}");
        }
        let p: TrainerParams = ron::from_str("(p_gen: 0, successor_threshold: 0.2)").unwrap();
        assert_eq!((p.p_gen, p.successor_threshold), (0.0, 0.2));
    }

    #[test]
    fn retired_fields_are_refused_unless_at_the_kept_value() {
        let kept = "(evaluation_policy: Greedy, training_selection: Gated, \
                    candidate_filter: Discounted, successor_weighting: Responsibility, \
                    greedy_repeat_limit: None, seed: 4, funnel: (fail_timeouts: false))";
        let want = TrainerParams::default().seed(4);
        assert_eq!(ron::from_str::<TrainerParams>(kept).unwrap(), want);
        for (text, field) in [
            (
                "(evaluation_policy: Softmax)",
                "`evaluation_policy: Softmax`",
            ),
            (
                "(training_selection: AllSkills)",
                "`training_selection: AllSkills`",
            ),
            (
                "(candidate_filter: Improving)",
                "`candidate_filter: Improving`",
            ),
            (
                "(successor_weighting: Literal)",
                "`successor_weighting: Literal`",
            ),
            ("(greedy_repeat_limit: Some(5))", "`greedy_repeat_limit: 5`"),
            ("(funnel: (fail_timeouts: true))", "`fail_timeouts: true`"),
        ] {
            let err = ron::from_str::<TrainerParams>(text)
                .unwrap_err()
                .to_string();
            assert!(err.contains(field), "{text}: {err}");
            assert!(err.contains("commit 689973c"), "{text}: {err}");
            let err = ron::from_str::<crate::formats::StoredParams>(text)
                .unwrap_err()
                .to_string();
            assert!(err.contains(field), "written {text}: {err}");
        }
        let written = ron::to_string(&TrainerParams::default()).unwrap();
        for retired in RETIRED_TRAINER_FIELDS {
            assert!(
                !written.contains(&format!("{}:", retired.key.name)),
                "{written}"
            );
        }
    }

    /// A configuration a person writes leaves fields out for their defaults.
    #[test]
    fn fields_left_out_of_a_configuration_are_the_defaults() {
        let person: TrainerParams = ron::from_str("(seed: 2, funnel: (gamma: 0.9))").unwrap();
        assert_eq!(person.validation_episodes, 50);
        assert_eq!(person.funnel.greedy_retry_values, 1);
    }

    #[test]
    fn checkpoint_schedule() {
        let c = TrainerParams::default()
            .training_episodes(40)
            .checkpoint_every(25)
            .check()
            .unwrap();
        assert_eq!(c.checkpoints_after(0), 1);
        assert_eq!(c.checkpoints_after(24), 1);
        assert_eq!(c.checkpoints_after(25), 2);
        assert_eq!(c.checkpoints_after(39), 2);
        assert_eq!(c.checkpoints_after(40), 3);
        assert_eq!(c.checkpoints(), 3);
        assert_eq!(c.checkpoint_episodes(2), 40);
        let c = TrainerParams::default()
            .training_episodes(50)
            .check()
            .unwrap();
        assert_eq!(c.checkpoints(), 3);
    }
}
