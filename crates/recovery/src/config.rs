//! The run configuration: [`TrainerParams`] (plain data, serde, defaults) is checked into a
//! [`TrainerConfig`], the only type the [`crate::Trainer`] accepts.

use funnel_core::migrate::{
    Key, Retired, Scalar, Within, check_retired, retired_keys, take_fields,
};
use funnel_core::{FunnelConfig, FunnelParams, WRITTEN_FIELDS, set_written_fields};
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
    /// Sets `funnel`.
    funnel: FunnelParams,
    /// Sets `seed`.
    seed: u64,
    /// Sets `exploration_episodes`.
    exploration_episodes: usize,
    /// Sets `training_episodes`.
    training_episodes: usize,
    /// Sets `checkpoint_every`.
    checkpoint_every: usize,
    /// Sets `evaluation_episodes`.
    evaluation_episodes: usize,
    /// Sets `evaluate_demonstration`.
    evaluate_demonstration: bool,
    /// Sets `max_steps`.
    max_steps: usize,
    /// Sets `successor_threshold`.
    successor_threshold: f64,
    /// Sets `p_gen`.
    p_gen: f64,
    /// Sets `reuse_radius`.
    reuse_radius: Option<f64>,
    /// Sets `validation_episodes`.
    validation_episodes: usize,
}}

/// The fields older builds kept in [`TrainerParams::funnel`] (as `FunnelParams` fields).
pub const MOVED_FROM_FUNNEL: &[Key] = &[Key::scalar("successor_threshold"), Key::scalar("p_gen")];

/// The fields taken out of `funnel` in a file a program wrote: those of [`MOVED_FROM_FUNNEL`],
/// and those of [`funnel_core::WRITTEN_FIELDS`] ([`funnel_core::set_written_fields`]).
const WRITTEN_FUNNEL_FIELDS: &[Key] = &[
    MOVED_FROM_FUNNEL[0],
    MOVED_FROM_FUNNEL[1],
    WRITTEN_FIELDS[0],
];

/// The trainer field that files of builds before it leave out: they deployed every
/// checkpoint's newest model, which `validation_episodes: 0` keeps.
const VALIDATION_FIELD: &str = "validation_episodes";
const VALIDATION_KEY: [Key; 1] = [Key::scalar(VALIDATION_FIELD)];

/// The fields of [`TrainerParams`] that were measured, not adopted and removed. A file may
/// hold them with the value the trainer now always uses; any other value is refused
/// ([`funnel_core::migrate::Retired::check`]).
pub const RETIRED_TRAINER_FIELDS: [Retired; 5] = [
    Retired {
        key: Key::word("evaluation_policy", &["Greedy", "Softmax"]),
        kept: Scalar::Word("Greedy"),
        decision: "docs/DECISIONS.md, section 9",
    },
    Retired {
        key: Key::word("training_selection", &["Gated", "AllSkills"]),
        kept: Scalar::Word("Gated"),
        decision: "docs/DECISIONS.md, section 12",
    },
    Retired {
        key: Key::word("candidate_filter", &["Discounted", "Improving"]),
        kept: Scalar::Word("Discounted"),
        decision: "docs/DECISIONS.md, section 6",
    },
    Retired {
        key: Key::word("successor_weighting", &["Responsibility", "Literal"]),
        kept: Scalar::Word("Responsibility"),
        decision: "docs/DECISIONS.md, section 8",
    },
    Retired {
        key: Key::scalar("greedy_repeat_limit"),
        kept: Scalar::Nothing,
        decision: "docs/DECISIONS.md, sections 18 and 24",
    },
];

const RETIRED_KEYS: [Key; 5] = retired_keys(RETIRED_TRAINER_FIELDS);

impl Serialize for TrainerParams {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        TrainerParams::serialize(self, s)
    }
}

/// The derived reader of [`TrainerParams`], for [`take_fields`].
struct Plain(TrainerParams);

impl<'de> Deserialize<'de> for Plain {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        TrainerParams::deserialize(d).map(Plain)
    }
}

impl<'de> Deserialize<'de> for TrainerParams {
    /// Reads the fields as a person writes them (any subset; the others keep their
    /// defaults), after taking out those of [`RETIRED_TRAINER_FIELDS`]: a retired field with
    /// the value the trainer now always uses is dropped, any other value is an error that
    /// names it.
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let (Plain(params), taken) = take_fields(d, "", Within::Top, &RETIRED_KEYS)?;
        check_retired(&RETIRED_TRAINER_FIELDS, &taken).map_err(serde::de::Error::custom)?;
        Ok(params)
    }
}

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

impl TrainerParams {
    /// Reads trainer parameters from a file this or an older build wrote: older builds kept
    /// `successor_threshold` and `p_gen` inside `funnel`; their values are moved to the top
    /// level (where a file also gives one at the top level, the value in `funnel` wins), and
    /// where the file leaves them out `validation_episodes` is 0 and
    /// `funnel.greedy_retry_values` 0, the values of the builds before them
    /// ([`funnel_core::set_written_fields`]). For files a program wrote (run states, results folders), as
    /// `#[serde(deserialize_with = "TrainerParams::deserialize_any_version")]`; a
    /// configuration a person writes is read with `Deserialize`, which refuses the old place.
    pub fn deserialize_any_version<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let within = Within::FieldAndTop {
            field: "funnel",
            top: &VALIDATION_KEY,
        };
        let (mut params, taken): (Self, _) = take_fields(d, "", within, WRITTEN_FUNNEL_FIELDS)?;
        let number = |field: &str, v: Scalar| v.number(field).map_err(serde::de::Error::custom);
        let whole = |field: &str, v: Scalar| {
            v.whole(field, u32::MAX as usize)
                .map_err(serde::de::Error::custom)
        };
        params.validation_episodes = 0;
        for &(field, value) in &taken {
            match field {
                "p_gen" => params.p_gen = number(field, value)?,
                "successor_threshold" => params.successor_threshold = number(field, value)?,
                VALIDATION_FIELD => params.validation_episodes = whole(field, value)?,
                _ => {}
            }
        }
        set_written_fields(&mut params.funnel, &taken).map_err(serde::de::Error::custom)?;
        Ok(params)
    }
}

fn invalid(field: &'static str, value: impl ToString, reason: &'static str) -> RecoveryError {
    RecoveryError::InvalidParam {
        field,
        value: value.to_string(),
        reason,
    }
}

fn at_least_one(field: &'static str, v: usize) -> Result<(), RecoveryError> {
    if v == 0 {
        Err(invalid(field, 0, "must be >= 1"))
    } else {
        Ok(())
    }
}

impl TrainerParams {
    /// Validates every field (the funnel parameters through [`FunnelParams::check`]) and
    /// returns the checked configuration.
    pub fn check(self) -> Result<TrainerConfig, RecoveryError> {
        let funnel = self.funnel.clone().check()?;
        at_least_one("exploration_episodes", self.exploration_episodes)?;
        at_least_one("checkpoint_every", self.checkpoint_every)?;
        at_least_one("evaluation_episodes", self.evaluation_episodes)?;
        at_least_one("max_steps", self.max_steps)?;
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
    fn files_of_older_builds_move_the_fields() {
        let read = |text: &str| {
            let mut de = ron::Deserializer::from_str(text).unwrap();
            TrainerParams::deserialize_any_version(&mut de).unwrap()
        };
        let old = read("(seed: 3, funnel: (p_gen: 0.0, gamma: 0.9, successor_threshold: 0.2))");
        let want = TrainerParams::default()
            .seed(3)
            .funnel(FunnelParams::default().gamma(0.9))
            .p_gen(0.0)
            .successor_threshold(0.2);
        // Builds before retry values were on by default left them out when 0, and had no
        // validation.
        let off = want
            .clone()
            .funnel(want.funnel.clone().greedy_retry_values(0))
            .validation_episodes(0);
        assert_eq!(old, off);
        let text = ron::ser::to_string(&want).unwrap();
        assert!(text.contains("greedy_retry_values:1"), "{text}");
        assert_eq!(read(&text), want);
        assert_eq!(ron::from_str::<TrainerParams>(&text).unwrap(), want);
    }

    #[test]
    fn retry_values_left_out_of_a_written_file_were_off_and_of_a_configuration_are_the_default() {
        let read = |text: &str| {
            let mut de = ron::Deserializer::from_str(text).unwrap();
            TrainerParams::deserialize_any_version(&mut de).map(|p| p.funnel.greedy_retry_values)
        };
        assert_eq!(read("(funnel: (gamma: 0.9))").unwrap(), 0);
        assert_eq!(read("(funnel: (greedy_retry_values: 2))").unwrap(), 2);
        let err = read("(funnel: (greedy_retry_values: 1.5))")
            .unwrap_err()
            .to_string();
        assert!(err.contains("`greedy_retry_values`: 1.5"), "{err}");
        let person: TrainerParams = ron::from_str("(funnel: (gamma: 0.9))").unwrap();
        assert_eq!(person.funnel.greedy_retry_values, 1);
    }

    /// A file may hold a retired trainer field at the value the trainer now always uses (a
    /// run state of an earlier build does); any other value is refused with a message that
    /// names it, and so is a retired funnel field, also in a written file.
    #[test]
    fn retired_fields_are_refused_unless_at_the_kept_value() {
        let kept = "(evaluation_policy: Greedy, training_selection: Gated, \
                    candidate_filter: Discounted, successor_weighting: Responsibility, \
                    greedy_repeat_limit: None, seed: 4, funnel: (fail_timeouts: false))";
        let want = TrainerParams::default().seed(4);
        assert_eq!(ron::from_str::<TrainerParams>(kept).unwrap(), want);
        let mut de = ron::Deserializer::from_str(kept).unwrap();
        let written = TrainerParams::deserialize_any_version(&mut de).unwrap();
        assert_eq!(written.seed, 4);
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
            let mut de = ron::Deserializer::from_str(text).unwrap();
            let err = TrainerParams::deserialize_any_version(&mut de)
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

    #[test]
    fn validation_left_out_of_a_written_file_was_off_and_of_a_configuration_is_the_default() {
        let read = |text: &str| {
            let mut de = ron::Deserializer::from_str(text).unwrap();
            TrainerParams::deserialize_any_version(&mut de).map(|p| p.validation_episodes)
        };
        assert_eq!(read("(seed: 2, funnel: (gamma: 0.9))").unwrap(), 0);
        assert_eq!(read("(validation_episodes: 7, seed: 2)").unwrap(), 7);
        for bad in ["-1", "2.5", "true"] {
            let err = read(&format!("(validation_episodes: {bad})"))
                .unwrap_err()
                .to_string();
            assert!(err.contains("`validation_episodes`"), "{bad}: {err}");
        }
        let person: TrainerParams = ron::from_str("(seed: 2)").unwrap();
        assert_eq!(person.validation_episodes, 50);
        let written = ron::to_string(&TrainerParams::default()).unwrap();
        assert!(written.contains("validation_episodes:50"), "{written}");
        assert_eq!(read(&written).unwrap(), 50);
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
