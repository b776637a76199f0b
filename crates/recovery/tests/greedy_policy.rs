//! The deployed policy ([`funnel_core::GreedyPolicy`]) in the trainer's evaluations, and the
//! episode hook, on a hand-made task whose model believes in a shortcut that the environment
//! never lets happen:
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
    EpisodeEnd, EpisodeHook, EpisodeRecord, HookError, RecoveryError, SkillLibrary, Trainer,
    TrainerConfig, TrainerParams,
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
/// a retry value, a0's first try is valued -4.204 and its retry -5.681, below a1.
fn model_with_retries(retry_values: usize) -> FunnelModel {
    retry_model(FunnelParams::default().greedy_retry_values(retry_values))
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

fn config() -> TrainerConfig {
    TrainerParams {
        max_steps: 12,
        ..TrainerParams::default()
    }
    .check()
    .unwrap()
}

fn replay<H: EpisodeHook<StuckWorld>>(hook: &mut H) -> Result<EpisodeRecord, RecoveryError> {
    replay_model(&model(), hook)
}

fn replay_model<H: EpisodeHook<StuckWorld>>(
    model: &FunnelModel,
    hook: &mut H,
) -> Result<EpisodeRecord, RecoveryError> {
    let trainer = Trainer::new(config(), library().demonstration().to_vec()).unwrap();
    let mut world = StuckWorld { at: S };
    trainer.replay_evaluation(&mut world, model, &mut library(), 0, 0, hook)
}

#[test]
fn with_retry_values_the_greedy_policy_leaves_a_skill_whose_retries_failed_in_the_record() {
    let looping = replay_model(&model_with_retries(0), &mut ()).unwrap();
    assert_eq!(looping.skills, vec![SkillId(0); 12]);
    let r = replay_model(&model_with_retries(1), &mut ()).unwrap();
    assert_eq!(r.skills, vec![SkillId(0), SkillId(1), SkillId(2)]);
    assert_eq!(r.end, EpisodeEnd::Goal);
}

#[test]
fn without_retries_in_the_record_the_greedy_policy_loops_on_the_stuck_skill() {
    let r = replay(&mut ()).unwrap();
    assert_eq!(r.end, EpisodeEnd::StepLimit);
    assert_eq!(r.skills, vec![SkillId(0); 12]);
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
    let r = replay(&mut hook).unwrap();
    assert_eq!(hook.resets, 1);
    assert_eq!(hook.skills, r.skills);
}

#[test]
fn a_failing_hook_ends_the_episode_with_its_error_as_the_source() {
    let mut hook = Counter {
        fail_at: Some(2),
        ..Counter::default()
    };
    let e = replay(&mut hook).unwrap_err();
    assert!(matches!(e, RecoveryError::Hook { step: 2, .. }), "{e:?}");
    let source = std::error::Error::source(&e).map(|s| s.to_string());
    assert_eq!(source.as_deref(), Some("camera unplugged"));
    assert!(
        !e.to_string().contains("camera unplugged"),
        "said twice: {e}"
    );
}

/// A run file of version 1 (written before the repeat limit, retired since) resumes, and so
/// does one that says the limit was off; one that set a limit is refused by name; a newer
/// version is refused.
#[test]
fn older_run_files_are_resumed_and_a_repeat_limit_is_refused() {
    let trainer = Trainer::new(config(), library().demonstration().to_vec()).unwrap();
    let text = trainer.save().unwrap();
    assert!(text.contains("format_version: 5"), "{text}");
    assert!(!text.contains("greedy_repeat_limit"), "{text}");
    let v1 = text.replace("format_version: 5", "format_version: 1");
    assert_eq!(Trainer::load(&v1).unwrap().config(), trainer.config());
    let with = |limit: &str| {
        text.replace(
            "(\n    format_version: 5,\n    params: (",
            &format!(
                "(\n    format_version: 3,\n    params: (\n        greedy_repeat_limit: {limit},"
            ),
        )
    };
    let off = with("None");
    assert_ne!(off, text);
    assert_eq!(Trainer::load(&off).unwrap().config(), trainer.config());
    let e = Trainer::load(&with("Some(3)")).err().unwrap().to_string();
    assert!(e.contains("`greedy_repeat_limit: 3`"), "{e}");
    let e = Trainer::load(&text.replace("format_version: 5", "format_version: 6"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("format version 6"), "{e}");
}

/// What the trainer evaluated is what the deployed policy chooses: on every recorded
/// evaluation episode of a toy run's checkpoints, a [`funnel_core::GreedyPolicy`] of the
/// checkpoint's deployed model, reset and asked at each state the episode visited, picks the
/// skills the trainer recorded.
#[test]
fn the_deployed_policy_chooses_what_the_evaluation_recorded() {
    use recovery::toy::{ToyEnv, demonstration};
    let params = TrainerParams::default()
        .seed(3)
        .exploration_episodes(30)
        .training_episodes(40)
        .checkpoint_every(20)
        .evaluation_episodes(20)
        .validation_episodes(5);
    let mut trainer = Trainer::new(params.check().unwrap(), demonstration()).unwrap();
    let mut env = ToyEnv::factory().unwrap();
    let mut compared = 0;
    while trainer.next_step() != recovery::Step::Done {
        let step = trainer
            .step(&mut env, &ToyEnv::factory, &mut recovery::NoObserver)
            .unwrap();
        let recovery::Step::Evaluate { checkpoint: k } = step else {
            continue;
        };
        let model = trainer.deployed_model().unwrap().clone();
        for record in &trainer.checkpoints()[k].evaluation.episodes {
            let mut states = States::default();
            let mut library = trainer.library().clone();
            let again = trainer
                .replay_evaluation(
                    &mut env,
                    &model,
                    &mut library,
                    k,
                    record.episode,
                    &mut states,
                )
                .unwrap();
            let at = format!("checkpoint {k}, episode {}", record.episode);
            assert_eq!(again.skills, record.skills, "{at}");
            let mut policy = model.policy();
            policy.reset();
            let chosen: Vec<SkillId> = states.visited[..record.skills.len()]
                .iter()
                .map(|z| policy.select(z).unwrap().unwrap())
                .collect();
            assert_eq!(chosen, record.skills, "{at}");
            compared += record.skills.len();
        }
    }
    assert!(compared > 100, "{compared} choices compared");
}

/// The states an episode visited: its start and every state a skill ended in.
#[derive(Default)]
struct States {
    visited: Vec<AugmentedState>,
}

impl<E> EpisodeHook<E> for States {
    fn after_reset(&mut self, _: &mut E, z: &AugmentedState) -> Result<(), HookError> {
        self.visited.push(z.clone());
        Ok(())
    }

    fn after_skill(&mut self, _: &mut E, _: &Skill, tr: &Transition) -> Result<(), HookError> {
        self.visited.push(tr.next.clone());
        Ok(())
    }
}
