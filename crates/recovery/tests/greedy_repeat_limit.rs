//! The greedy policy's repeat limit and the episode hook, on a hand-made task whose model
//! believes in a shortcut that the environment never lets happen:
//!
//! ```text
//!   in the data:   S (0,0) --a0--> goal                         (a0 valued best from S)
//!                  S (0,0) --a1--> M (10,0) --a2--> goal
//!   in the world:  S (0,0) --a0--> S (stuck)                    (an endless loop on S)
//! ```
//!
//! and on a model whose data also hold retries of a0 at S that stayed there
//! (`funnel.greedy_retry_values`).

use funnel_core::{
    AugmentedState, Experience, FunnelModel, FunnelParams, Skill, SkillEnvironment, SkillId,
    StateLayout, Terminal, Transition,
};
use recovery::{
    EpisodeEnd, EpisodeHook, HookError, RecoveryError, SkillLibrary, Trainer, TrainerConfig,
    TrainerParams,
};

const S: [f64; 2] = [0.0, 0.0];
const M: [f64; 2] = [10.0, 0.0];
const G: [f64; 2] = [20.0, 0.0];

mod common;

fn z(p: [f64; 2], k: usize, i: usize) -> AugmentedState {
    AugmentedState::new(common::jittered(p, k, i), vec![], vec![1.0])
}

fn exp(from: [f64; 2], skill: u32, to: [f64; 2], goal: bool, k: usize) -> Experience {
    Experience {
        z: z(from, k, 0),
        skill: SkillId(skill),
        reward: -1.0,
        z_next: z(to, k, 1),
        duration: 1.0,
        terminal: goal.then_some(Terminal::Goal),
    }
}

fn model() -> FunnelModel {
    let mut data = Vec::new();
    for k in 0..10 {
        data.push(exp(S, 0, G, true, k));
        data.push(exp(S, 1, M, false, k));
        data.push(exp(M, 2, G, true, k));
    }
    let config = FunnelParams::default().check().unwrap();
    FunnelModel::fit(&data, &config).unwrap().0
}

/// The data of `funnel-core`'s `retry_values_value_a_retry_by_what_the_records_retries_realised`
/// on this task: a0 reaches the goal from S in 10 episodes and in 10 others stays at S twice
/// before the time runs out; a1 (S to M) and a2 (M to the goal) 10 times each, apart. With
/// one value per funnel a0 is valued -4.770 above a1's -5.083, before and after a try; with
/// a retry value, a0's first try is valued -4.204 and its retry -5.681, below a1. These are
/// the values of timeouts that bootstrap; with `fail_timeouts` see
/// [`model_with_failed_timeouts`].
fn model_with_retries(retry_values: usize) -> FunnelModel {
    let params = FunnelParams {
        greedy_retry_values: retry_values,
        fail_timeouts: false,
        ..FunnelParams::default()
    };
    retry_model(params)
}

/// The data of [`model_with_retries`] with timeouts that fail (`fail_timeouts`) and `n` retry
/// values. Without them the 10 timed-out retries end at the floor -20, and so do the first
/// tries they followed: a0 is valued `(10 * -1 + 20 * -20 - 20) / 31 = -13.87`, below a1's
/// -5.083, before a try. With one, the first tries are cut where a1 is greedy after one try,
/// and a0's first try keeps -4.204.
fn model_with_failed_timeouts(retry_values: usize) -> FunnelModel {
    let params = FunnelParams::default().fail_timeouts(true);
    retry_model(params.greedy_retry_values(retry_values))
}

fn retry_model(params: FunnelParams) -> FunnelModel {
    let mut data = Vec::new();
    for k in 0..10 {
        data.push(exp(S, 0, G, true, k));
        let again = z(S, k + 10, 1);
        let mut first = exp(S, 0, S, false, k + 10);
        first.z_next = again.clone();
        let mut retry = exp(S, 0, S, false, k + 20);
        retry.z = again;
        retry.terminal = Some(Terminal::Timeout);
        data.extend([first, retry]);
        data.push(exp(S, 1, M, false, k + 30));
        data.push(exp(M, 2, G, true, k + 30));
    }
    FunnelModel::fit(&data, &params.check().unwrap()).unwrap().0
}

fn library() -> SkillLibrary {
    common::library(&[G, M, G])
}

/// Skill 0 never moves; skill 1 goes to M, skill 2 to the goal.
struct StuckWorld {
    at: [f64; 2],
}

#[derive(Debug, thiserror::Error)]
#[error("never")]
struct Never;

impl SkillEnvironment for StuckWorld {
    type Error = Never;

    fn layout(&self) -> StateLayout {
        StateLayout {
            pose: 2,
            object: 0,
            mode: 1,
        }
    }

    fn reset(&mut self, _seed: u64) -> Result<AugmentedState, Never> {
        self.at = S;
        Ok(AugmentedState::new(S.to_vec(), vec![], vec![1.0]))
    }

    fn execute(&mut self, skill: &Skill) -> Result<Transition, Never> {
        if skill.id != SkillId(0) {
            self.at = [skill.goal[0], skill.goal[1]];
        }
        let goal = self.at == G;
        Ok(Transition {
            next: AugmentedState::new(self.at.to_vec(), vec![], vec![1.0]),
            reward: -1.0,
            duration: 1.0,
            distance: 0.0,
            terminal: goal.then_some(Terminal::Goal),
        })
    }
}

fn config(limit: Option<usize>) -> TrainerConfig {
    TrainerParams {
        max_steps: 12,
        greedy_repeat_limit: limit,
        ..TrainerParams::default()
    }
    .check()
    .unwrap()
}

fn replay<H: EpisodeHook<StuckWorld>>(
    limit: Option<usize>,
    hook: &mut H,
) -> Result<recovery::EpisodeRecord, RecoveryError> {
    replay_model(&model(), limit, hook)
}

fn replay_model<H: EpisodeHook<StuckWorld>>(
    model: &FunnelModel,
    limit: Option<usize>,
    hook: &mut H,
) -> Result<recovery::EpisodeRecord, RecoveryError> {
    let trainer = Trainer::new(config(None), library().demonstration().to_vec()).unwrap();
    let mut world = StuckWorld { at: S };
    trainer.replay_evaluation(
        &mut world,
        model,
        &mut library(),
        &config(limit),
        0,
        0,
        hook,
    )
}

#[test]
fn with_retry_values_the_greedy_policy_leaves_a_skill_whose_retries_failed_in_the_record() {
    let looping = replay_model(&model_with_retries(0), None, &mut ()).unwrap();
    assert_eq!(looping.skills, vec![SkillId(0); 12]);
    let r = replay_model(&model_with_retries(1), None, &mut ()).unwrap();
    assert_eq!(r.skills, vec![SkillId(0), SkillId(1), SkillId(2)]);
    assert_eq!(r.end, EpisodeEnd::Goal);
    // Under a repeat limit too, a retry is valued by its retry value.
    let limited = replay_model(&model_with_retries(1), Some(5), &mut ()).unwrap();
    assert_eq!(limited.skills, r.skills);
    let failed = replay_model(&model_with_failed_timeouts(0), None, &mut ()).unwrap();
    assert_eq!(failed.skills, vec![SkillId(1), SkillId(2)]);
    let default = replay_model(&model_with_failed_timeouts(1), None, &mut ()).unwrap();
    assert_eq!(default.skills, r.skills);
}

#[test]
fn without_a_limit_the_greedy_policy_loops_on_the_stuck_skill() {
    let r = replay(None, &mut ()).unwrap();
    assert_eq!(r.end, EpisodeEnd::StepLimit);
    assert_eq!(r.skills, vec![SkillId(0); 12]);
}

#[test]
fn with_a_limit_it_takes_the_next_best_skill_after_k_tries() {
    for k in [1, 2, 5] {
        let r = replay(Some(k), &mut ()).unwrap();
        let mut expected = vec![SkillId(0); k];
        expected.extend([SkillId(1), SkillId(2)]);
        assert_eq!(r.skills, expected, "limit {k}");
        assert_eq!(r.end, EpisodeEnd::Goal);
    }
}

#[test]
fn a_limit_of_zero_is_refused_by_name() {
    let e = TrainerParams {
        greedy_repeat_limit: Some(0),
        ..TrainerParams::default()
    }
    .check()
    .unwrap_err()
    .to_string();
    assert!(e.contains("greedy_repeat_limit"), "{e}");
}

/// Counts the calls; fails at the skill numbered `fail_at` (1-based), if any.
#[derive(Default)]
struct Counter {
    resets: usize,
    skills: Vec<SkillId>,
    fail_at: Option<usize>,
}

impl EpisodeHook<StuckWorld> for Counter {
    fn after_reset(&mut self, world: &mut StuckWorld, z: &AugmentedState) -> Result<(), HookError> {
        assert_eq!(z.pose, world.at.to_vec());
        self.resets += 1;
        Ok(())
    }

    fn after_skill(
        &mut self,
        world: &mut StuckWorld,
        skill: &Skill,
        tr: &Transition,
    ) -> Result<(), HookError> {
        assert_eq!(tr.next.pose, world.at.to_vec());
        self.skills.push(skill.id);
        if Some(self.skills.len()) == self.fail_at {
            return Err("camera unplugged".into());
        }
        Ok(())
    }
}

#[test]
fn the_hook_sees_the_reset_and_every_skill() {
    let mut hook = Counter::default();
    let r = replay(Some(2), &mut hook).unwrap();
    assert_eq!(hook.resets, 1);
    assert_eq!(hook.skills, r.skills);
}

#[test]
fn a_failing_hook_ends_the_episode_with_its_error_as_the_source() {
    let mut hook = Counter {
        fail_at: Some(2),
        ..Counter::default()
    };
    let e = replay(Some(2), &mut hook).unwrap_err();
    assert!(matches!(e, RecoveryError::Hook { step: 2, .. }), "{e:?}");
    let source = std::error::Error::source(&e).map(|s| s.to_string());
    assert_eq!(source.as_deref(), Some("camera unplugged"));
    assert!(
        !e.to_string().contains("camera unplugged"),
        "said twice: {e}"
    );
}

#[test]
fn a_version_1_run_file_is_resumed_without_the_limit() {
    let trainer = Trainer::new(config(Some(3)), library().demonstration().to_vec()).unwrap();
    let text = trainer.save().unwrap();
    assert!(text.contains("format_version: 4"), "{text}");
    let old = text
        .replace("format_version: 4", "format_version: 1")
        .replace("greedy_repeat_limit: Some(3),", "");
    let loaded = Trainer::load(&old).unwrap();
    assert_eq!(loaded.config().greedy_repeat_limit, None);
    assert_eq!(
        Trainer::load(&text).unwrap().config().greedy_repeat_limit,
        Some(3)
    );
    let e = Trainer::load(&text.replace("format_version: 4", "format_version: 5"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("format version 5"), "{e}");
}
