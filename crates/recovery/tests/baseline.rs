//! The demonstration-with-retries baseline and the robot cost of a run, on the toy environment (see `recovery::toy`).

use funnel_core::SkillId;
use recovery::toy::{ToyEnv, demonstration};
use recovery::{
    EpisodeEnd, NoObserver, Phase, RecoveryError, RetryRule, Step, Trainer, TrainerParams,
    environment_seed, run_demonstration,
};

fn trainer(seed: u64) -> Trainer {
    let p = TrainerParams::default()
        .seed(seed)
        .exploration_episodes(5)
        .training_episodes(0)
        .evaluation_episodes(20);
    Trainer::new(p.check().unwrap(), demonstration()).unwrap()
}

#[test]
fn zero_retries_is_the_demonstration_on_the_evaluation_episodes() {
    let mut t = trainer(3);
    let mut env = ToyEnv::factory().unwrap();
    while t.next_step() != Step::EvaluateDemonstration {
        t.step(&mut env, &ToyEnv::factory, &mut NoObserver).unwrap();
    }
    t.step(&mut env, &ToyEnv::factory, &mut NoObserver).unwrap();
    let open_loop = t
        .evaluate_retry_baseline(&ToyEnv::factory, RetryRule::NONE)
        .unwrap();
    assert_eq!(Some(&open_loop), t.demonstration_baseline());
    // The same episodes as a direct run on the evaluation seeds.
    for (e, r) in open_loop.episodes.iter().enumerate() {
        let seed = environment_seed(3, Phase::Evaluation { checkpoint: 0 }, e);
        let direct = run_demonstration(
            &mut env,
            &demonstration(),
            Phase::DemoBaseline,
            e,
            seed,
            &mut Vec::new(),
            &mut (),
        )
        .unwrap();
        assert_eq!(&direct, r);
    }
}

#[test]
fn a_skill_that_misses_its_goal_runs_again_up_to_the_retries() {
    let t = trainer(4);
    let rule = RetryRule {
        retries: 2,
        tolerance: 3.0,
    };
    let ev = t.evaluate_retry_baseline(&ToyEnv::factory, rule).unwrap();
    let d2 = SkillId(2);
    for r in &ev.episodes {
        // d2 aims at (40, 0) behind the wall at x = 35: never within 3 cm, so it runs three
        // times in every episode that gets to it; d0 and d1 end within 3 cm of their goals
        // unless the 1 cm noise says otherwise, so they run once or more.
        let runs = r.skills.iter().filter(|&&k| k == d2).count();
        assert_eq!(runs, 3, "episode {}: skills {:?}", r.episode, r.skills);
        assert!(r.skills.len() <= 4 * 3);
        assert_eq!(r.skills.first(), Some(&SkillId(0)));
        assert!(matches!(
            r.end,
            EpisodeEnd::Goal | EpisodeEnd::SequenceEnd | EpisodeEnd::Timeout
        ));
    }
    // Without retries every episode runs each skill once.
    let open = t
        .evaluate_retry_baseline(&ToyEnv::factory, RetryRule::NONE)
        .unwrap();
    assert!(open.episodes.iter().all(|r| r.skills.len() <= 4));
    assert_ne!(open, ev);
}

#[test]
fn an_invalid_rule_is_refused_naming_its_field() {
    let t = trainer(5);
    for (rule, field) in [
        (
            RetryRule {
                retries: 1,
                tolerance: f64::NAN,
            },
            "tolerance",
        ),
        (
            RetryRule {
                retries: 1,
                tolerance: 0.0,
            },
            "tolerance",
        ),
        (
            RetryRule {
                retries: usize::MAX,
                tolerance: 3.0,
            },
            "retries",
        ),
    ] {
        match t.evaluate_retry_baseline(&ToyEnv::factory, rule) {
            Err(RecoveryError::InvalidParam { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{rule:?}: {other:?}"),
        }
    }
}

/// The toy, counting its resets in a counter shared by every copy the factory makes.
struct Counting {
    inner: ToyEnv,
    resets: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl funnel_core::SkillEnvironment for Counting {
    type Error = <ToyEnv as funnel_core::SkillEnvironment>::Error;
    fn layout(&self) -> funnel_core::StateLayout {
        self.inner.layout()
    }
    fn reset(&mut self, seed: u64) -> Result<funnel_core::AugmentedState, Self::Error> {
        self.resets
            .fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        self.inner.reset(seed)
    }
    fn execute(
        &mut self,
        skill: &funnel_core::Skill,
    ) -> Result<funnel_core::Transition, Self::Error> {
        self.inner.execute(skill)
    }
}

#[test]
fn with_one_thread_each_evaluation_episode_is_reported_as_it_ends() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let resets = Arc::new(AtomicUsize::new(0));
    let factory = || {
        ToyEnv::factory().map(|inner| Counting {
            inner,
            resets: Arc::clone(&resets),
        })
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut t = trainer(6);
    let mut env = factory().unwrap();
    // (phase, resets when the episode was reported)
    let mut seen: Vec<(Phase, usize)> = Vec::new();
    let mut observer = |e: &recovery::Event<'_>| {
        if let recovery::Event::EpisodeFinished { record } = e {
            seen.push((record.phase, resets.load(Ordering::SeqCst)));
        }
    };
    pool.install(|| {
        while t.next_step() != Step::Done {
            t.step(&mut env, &factory, &mut observer).unwrap();
        }
    });
    // Every episode (exploration, demonstration baseline, validation, evaluation) reported
    // right after its own reset, before the next one.
    assert_eq!(seen.len(), resets.load(Ordering::SeqCst));
    for (k, (phase, at)) in seen.iter().enumerate() {
        assert_eq!(
            *at,
            k + 1,
            "episode {k} ({phase:?}) reported after {at} resets"
        );
    }
    assert!(seen.iter().any(|s| matches!(s.0, Phase::Evaluation { .. })));
    assert!(seen.iter().any(|s| s.0 == Phase::DemoBaseline));
}

#[test]
fn the_robot_cost_counts_exploration_training_and_validation_up_to_a_checkpoint() {
    let p = TrainerParams::default()
        .seed(7)
        .exploration_episodes(6)
        .training_episodes(4)
        .checkpoint_every(2)
        .evaluation_episodes(3)
        .validation_episodes(5);
    let mut t = Trainer::new(p.check().unwrap(), demonstration()).unwrap();
    t.run(&ToyEnv::factory, &mut NoObserver).unwrap();
    assert_eq!(t.checkpoints().len(), 3);
    let costs: Vec<_> = (0..3).map(|c| t.robot_cost(c).unwrap()).collect();
    assert_eq!(t.robot_cost(3), None);
    for (c, cost) in costs.iter().enumerate() {
        assert_eq!(
            (cost.exploration, cost.training, cost.validation),
            (6, 2 * c, 5 * (c + 1))
        );
        assert_eq!(cost.episodes(), 6 + 2 * c + 5 * (c + 1));
    }
    // By hand for checkpoint 1: every record counted, the evaluations not.
    let records: Vec<&recovery::EpisodeRecord> = t
        .exploration()
        .iter()
        .chain(&t.training()[..2])
        .chain(
            t.checkpoints()[..2]
                .iter()
                .flat_map(|c| &c.validation.as_ref().unwrap().episodes),
        )
        .collect();
    let time: f64 = records.iter().map(|r| r.duration).sum();
    let probes: usize = records
        .iter()
        .map(|r| {
            r.skills.len() - usize::from(matches!(r.end, EpisodeEnd::Goal | EpisodeEnd::Timeout))
        })
        .sum();
    assert!((costs[1].robot_time_s - time).abs() < 1e-9);
    assert_eq!(costs[1].probes, probes);
    assert!(costs[2].robot_time_s > costs[1].robot_time_s && costs[1].probes > costs[0].probes);
}
