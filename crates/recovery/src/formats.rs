//! Reading the files of older builds, in one place: run states ([`crate::Trainer::save`]),
//! skill libraries ([`crate::SkillLibrary::to_ron`]) and the trainer parameters that run
//! states and results folders hold. Each carries a format version; a reader takes the fields
//! of older versions out unparsed ([`funnel_core::migrate::take_fields`]) and upgrades the
//! file step by step to the current version ([`upgrade_params`]); the writer writes
//! every field. The model files inside a run state are model files of their own version
//! (their steps: [`funnel_core::migrate`]).
//!
//! | file | version | what the next version changed | an older file reads |
//! |---|---|---|---|
//! | run state | 1 | `greedy_repeat_limit` added (retired since) | as it is |
//! | | 2 | `successor_threshold` and `p_gen` left `funnel` for the top level | them at the top level (the value in `funnel` wins) |
//! | | 3 | validation (`validation_episodes`, the deployed model) | `validation_episodes: 0`, each checkpoint deploying its own model |
//! | | 4 | every field written; version 4 builds left out `funnel.greedy_retry_values` when 0 | it as 0 |
//! | | 5 | (current) | |
//! | skill library | 1 | (current) | |
//! | results folder (`experiment.ron`) | 0 (no `format_version`) | as run state 1 to 4, every step | as a run state of version 1 |
//! | | 1 | (current; its parameters as run state 5) | |

use funnel_core::migrate::{Key, RETRY_VALUES_KEY, Stored, TakeOut, Within, retry_values_step};

use crate::{MOVED_FROM_FUNNEL, TrainerParams, moved_message};

/// Version of the run file format written by [`crate::Trainer::save`]; [`crate::Trainer::load`]
/// reads every version from 1.
pub const RUN_FORMAT_VERSION: u32 = 5;

/// The trainer field that run states before version 4 leave out: they deployed every
/// checkpoint's newest model, which `validation_episodes: 0` keeps.
const VALIDATION: &str = "validation_episodes";
const VALIDATION_KEY: [Key; 1] = [Key::scalar(VALIDATION)];

/// The fields taken out of `funnel` in a file a program wrote: those of [`MOVED_FROM_FUNNEL`]
/// and [`RETRY_VALUES_KEY`].
const TAKEN_FROM_FUNNEL: &[Key] = &[MOVED_FROM_FUNNEL[0], MOVED_FROM_FUNNEL[1], RETRY_VALUES_KEY];

/// Trainer parameters as a run state or a results folder holds them, before
/// [`upgrade_params`].
pub type StoredParams = Stored<TrainerParams>;

/// Run states and results folders: `validation_episodes`, and inside `funnel` the fields of
/// [`MOVED_FROM_FUNNEL`] and [`RETRY_VALUES_KEY`].
impl TakeOut for TrainerParams {
    const NAME: &'static str = "";
    const WITHIN: Within = Within::FieldAndTop {
        field: "funnel",
        top: &VALIDATION_KEY,
    };
    const KEYS: &'static [Key] = TAKEN_FROM_FUNNEL;
}

/// The parameters of a run state of format `version` (a results folder: see the module
/// documentation), upgraded step by step to the current one.
///
/// # Errors
/// A moved field in its old place in a file of version 3 or later, or a taken value of the
/// wrong kind, said with the field's name.
pub fn upgrade_params(stored: StoredParams, version: u32) -> Result<TrainerParams, String> {
    let Stored {
        value: mut params,
        taken,
    } = stored;
    for &(field, value) in &taken {
        match field {
            // 2 -> 3: moved out of `funnel`.
            "p_gen" | "successor_threshold" if version >= 3 => {
                return Err(moved_message(field));
            }
            "p_gen" => params.p_gen = value.number(field)?,
            "successor_threshold" => params.successor_threshold = value.number(field)?,
            VALIDATION => params.validation_episodes = value.whole(field, u32::MAX as usize)?,
            _ => {}
        }
    }
    // 3 -> 4: validation.
    if version < 4 && !taken.iter().any(|(k, _)| *k == VALIDATION) {
        params.validation_episodes = 0;
    }
    // 4 -> 5: every field written.
    retry_values_step(&mut params.funnel, &taken, version >= 5)?;
    Ok(params)
}

/// The run-state version whose steps upgrade the parameters of a results folder of
/// `version` (0: written before results folders had a version).
pub fn results_params_version(version: u32) -> u32 {
    if version == 0 { 1 } else { RUN_FORMAT_VERSION }
}

#[cfg(test)]
mod tests {
    use super::*;
    use funnel_core::FunnelParams;

    fn read(text: &str, version: u32) -> Result<TrainerParams, String> {
        let stored: StoredParams = ron::from_str(text).map_err(|e| e.to_string())?;
        upgrade_params(stored, version)
    }

    #[test]
    fn files_of_older_builds_move_the_fields() {
        let text = "(seed: 3, funnel: (p_gen: 0.0, gamma: 0.9, successor_threshold: 0.2))";
        let want = TrainerParams::default()
            .seed(3)
            .funnel(FunnelParams::default().gamma(0.9))
            .p_gen(0.0)
            .successor_threshold(0.2);
        // Builds before version 5 left retry values out when 0; before 4 they had no
        // validation.
        let off = want
            .clone()
            .funnel(want.funnel.clone().greedy_retry_values(0))
            .validation_episodes(0);
        assert_eq!(read(text, 2).unwrap(), off);
        let err = read(text, 3).unwrap_err();
        assert!(err.contains("is no longer a funnel parameter"), "{err}");
        let written = ron::ser::to_string(&StoredParams::current(want.clone())).unwrap();
        assert!(written.contains("greedy_retry_values:1"), "{written}");
        assert_eq!(read(&written, RUN_FORMAT_VERSION).unwrap(), want);
        assert_eq!(ron::from_str::<TrainerParams>(&written).unwrap(), want);
    }

    #[test]
    fn retry_values_left_out_were_off_before_version_5() {
        let retries = |text: &str, v| read(text, v).map(|p| p.funnel.greedy_retry_values);
        assert_eq!(retries("(funnel: (gamma: 0.9))", 4).unwrap(), 0);
        assert_eq!(retries("(funnel: (gamma: 0.9))", 5).unwrap(), 1);
        assert_eq!(retries("(funnel: (greedy_retry_values: 2))", 4).unwrap(), 2);
        let err = retries("(funnel: (greedy_retry_values: 1.5))", 5).unwrap_err();
        assert!(err.contains("`greedy_retry_values`: 1.5"), "{err}");
    }

    #[test]
    fn validation_left_out_was_off_before_version_4() {
        let validation = |text: &str, v| read(text, v).map(|p| p.validation_episodes);
        assert_eq!(validation("(seed: 2, funnel: (gamma: 0.9))", 3).unwrap(), 0);
        assert_eq!(validation("(seed: 2)", 4).unwrap(), 50);
        assert_eq!(
            validation("(validation_episodes: 7, seed: 2)", 3).unwrap(),
            7
        );
        for bad in ["-1", "2.5", "true"] {
            let err = validation(&format!("(validation_episodes: {bad})"), 5).unwrap_err();
            assert!(err.contains("`validation_episodes`"), "{bad}: {err}");
        }
        let written = ron::to_string(&TrainerParams::default()).unwrap();
        assert!(written.contains("validation_episodes:50"), "{written}");
        assert_eq!(validation(&written, 5).unwrap(), 50);
    }

    /// A run state may hold retired fields at the values the trainer now always uses.
    #[test]
    fn a_written_file_with_retired_fields_at_their_kept_values_reads() {
        let kept = "(evaluation_policy: Greedy, training_selection: Gated, \
                    candidate_filter: Discounted, successor_weighting: Responsibility, \
                    greedy_repeat_limit: None, seed: 4, funnel: (fail_timeouts: false))";
        assert_eq!(read(kept, 4).unwrap().seed, 4);
        let err = read("(funnel: (fail_timeouts: true))", 4).unwrap_err();
        assert!(err.contains("`fail_timeouts: true`"), "{err}");
    }

    #[test]
    fn results_folders_before_versions_take_every_step() {
        assert_eq!(results_params_version(0), 1);
        assert_eq!(results_params_version(1), RUN_FORMAT_VERSION);
    }
}
