//! The whole loop on the toy environment (see `recovery::toy` for its task graph).

use funnel_core::{Skill, SkillId};
use recovery::toy::{ToyEnv, demonstration};
use recovery::{
    Event, NoObserver, Node, RecoveryError, RecoveryRule, SkillOrigin, Step, Trainer, TrainerParams,
};

fn params(seed: u64) -> TrainerParams {
    TrainerParams::default()
        .seed(seed)
        .exploration_episodes(30)
        .training_episodes(40)
        .checkpoint_every(20)
        .evaluation_episodes(50)
}

/// The paper's greedy rule on `q` for the frozen policies: with the pessimistic greedy values
/// (the default, docs/DECISIONS.md section 16) the policy adopts a backtrack from the toy's
/// rare error state only after more experience than these 40 training episodes give (the
/// decisions example: 0.905 after 25 episodes against 0.953). The tests that use it check
/// what the generated skills do, not when the greedy policy trusts them.
fn paper_greedy(p: TrainerParams) -> TrainerParams {
    let funnel = p.funnel.clone().greedy_prior_count(0.0);
    p.funnel(funnel)
}

fn trainer(p: TrainerParams) -> Trainer {
    Trainer::new(p.check().unwrap(), demonstration()).unwrap()
}

/// Every generated skill, checked against the rules on the graph and model it was made from.
#[derive(Default)]
struct RuleChecker {
    generated: Vec<(Skill, SkillOrigin, [f64; 2], [f64; 2])>,
    violations: Vec<String>,
}

impl RuleChecker {
    fn observe(&mut self, event: &Event<'_>) {
        let Event::SkillGenerated {
            skill,
            origin,
            report,
            graph,
            model,
        } = event
        else {
            return;
        };
        let SkillOrigin::Recovery {
            from_region,
            to_region,
            rule,
            ..
        } = **origin
        else {
            self.violations
                .push(format!("{}: not a recovery skill", skill.id));
            return;
        };
        let ok_rule = match rule {
            RecoveryRule::Backtrack => graph.is_successor(to_region, Node::Region(from_region)),
            RecoveryRule::Skip => graph.successors(from_region).any(|s| match s {
                Node::Region(s) => graph.is_successor(s, Node::Region(to_region)),
                Node::Goal => false,
            }),
        };
        if !ok_rule || from_region == to_region {
            self.violations.push(format!(
                "{}: {rule:?} {from_region} -> {to_region} not allowed",
                skill.id
            ));
        }
        if graph
            .skills_reaching(from_region, Node::Region(to_region))
            .next()
            .is_some()
        {
            self.violations
                .push(format!("{}: target already reachable", skill.id));
        }
        let gamma = model.config().gamma;
        if let (Some(q), Some(qc)) = (
            model.region_value(from_region),
            model.region_value(to_region),
        ) && q > gamma * qc
        {
            self.violations
                .push(format!("{}: fails the value filter", skill.id));
        }
        let mean = |r: usize| {
            let m = model.regions()[r].gaussian.mean();
            [m[0], m[1]]
        };
        if skill.goal != mean(to_region).to_vec() {
            self.violations
                .push(format!("{}: goal is not the target's mean", skill.id));
        }
        if report.current != from_region || report.best().map(|c| c.region) != Some(to_region) {
            self.violations
                .push(format!("{}: not the best candidate", skill.id));
        }
        self.generated.push((
            (*skill).clone(),
            (*origin).clone(),
            mean(from_region),
            mean(to_region),
        ));
    }
}

#[test]
fn recovery_skills_repair_the_error_and_skip_the_detour() {
    // The paper's literal rule (every proposal becomes a new skill), so that the skip from the
    // start shows up as a generated skill rather than as a reused demonstrated one.
    let mut t = trainer(paper_greedy(params(5).reuse_radius(None)));
    let mut checker = RuleChecker::default();
    t.run(&ToyEnv::factory, &mut |e: &Event<'_>| checker.observe(e))
        .unwrap();
    assert!(checker.violations.is_empty(), "{:?}", checker.violations);
    assert!(!checker.generated.is_empty());

    // The backtrack that repairs the error: from against the post (x = 24.95) back to B.
    let near = |p: [f64; 2], q: [f64; 2], tol: f64| (p[0] - q[0]).hypot(p[1] - q[1]) < tol;
    let backtrack: Vec<SkillId> = checker
        .generated
        .iter()
        .filter(|(_, origin, from, to)| {
            matches!(
                origin,
                SkillOrigin::Recovery {
                    rule: RecoveryRule::Backtrack,
                    ..
                }
            ) && (from[0] - 24.95).abs() < 0.2
                && from[1] < -0.5
                && near(*to, [15.0, 0.0], 2.5)
        })
        .map(|(s, ..)| s.id)
        .collect();
    assert!(
        !backtrack.is_empty(),
        "no backtrack from the post to B: {:?}",
        checker
            .generated
            .iter()
            .map(|(_, o, f, t)| (o.clone(), *f, *t))
            .collect::<Vec<_>>()
    );
    // The skip that removes the detour: from the start straight past A.
    let skip = checker.generated.iter().any(|(_, origin, from, to)| {
        matches!(
            origin,
            SkillOrigin::Recovery {
                rule: RecoveryRule::Skip,
                ..
            }
        ) && near(*from, [0.0, 0.0], 1.0)
            && to[0] > 10.0
    });
    assert!(skip, "no skip from the start region");

    let demo = t.demonstration_baseline().unwrap();
    let curve = t.success_curve();
    let last = &t.checkpoints().last().unwrap().evaluation;
    // The frozen final policy no longer takes the detour d0 ...
    let detours = last
        .episodes
        .iter()
        .filter(|e| e.skills.first() == Some(&SkillId(0)))
        .count();
    assert!(detours * 10 <= last.episodes.len(), "{detours} detours");
    // ... uses the backtrack to recover, and succeeds in those episodes.
    let repaired = last
        .episodes
        .iter()
        .filter(|e| e.success() && e.skills.iter().any(|s| backtrack.contains(s)))
        .count();
    assert!(repaired > 0, "the backtrack never repaired an episode");
    // Success rises from the demonstration's to near 100%.
    assert!(demo.success_rate() < 0.9, "demo {}", demo.success_rate());
    assert!(curve.last().unwrap().1 >= 0.95, "curve {curve:?}");
    assert!(curve.last().unwrap().1 >= demo.success_rate() + 0.08);
}

#[test]
fn checkpoint_curve_is_identical_on_one_and_two_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut t = trainer(params(11).training_episodes(20).checkpoint_every(10));
            t.run(&ToyEnv::factory, &mut NoObserver).unwrap();
            (t.success_curve(), t.save().unwrap())
        })
    };
    let (curve1, state1) = run(1);
    let (curve2, state2) = run(2);
    assert_eq!(curve1.len(), 3);
    assert_eq!(curve1, curve2);
    assert!(
        state1 == state2,
        "run states differ between 1 and 2 threads"
    );
}

#[test]
fn resume_after_save_gives_identical_results() {
    let p = params(5)
        .training_episodes(12)
        .checkpoint_every(6)
        .evaluation_episodes(20);
    let mut straight = trainer(p.clone());
    straight.run(&ToyEnv::factory, &mut NoObserver).unwrap();

    // Save and reload after every step (mid-exploration, after the fit, between training
    // episodes, after checkpoints).
    let mut t = trainer(p);
    let mut env = ToyEnv::default();
    let mut steps = 0;
    while t.next_step() != Step::Done {
        t.step(&mut env, &ToyEnv::factory, &mut NoObserver).unwrap();
        let text = t.save().unwrap();
        t = Trainer::load(&text).unwrap();
        assert_eq!(
            t.save().unwrap(),
            text,
            "save/load/save is not a fixed point"
        );
        // A fresh environment each time: all randomness comes from the reset seeds.
        env = ToyEnv::default();
        steps += 1;
    }
    assert!(steps > 40);
    assert!(
        t.save().unwrap() == straight.save().unwrap(),
        "resumed run differs"
    );
    assert_eq!(t.success_curve(), straight.success_curve());
}

/// An environment that fails: at reset in some episodes, in the middle of others.
struct Flaky {
    inner: ToyEnv,
    seed: u64,
    steps: usize,
}

#[derive(Debug, thiserror::Error)]
#[error("simulation diverged")]
struct Diverged;

impl funnel_core::SkillEnvironment for Flaky {
    type Error = Diverged;
    fn layout(&self) -> funnel_core::StateLayout {
        self.inner.layout()
    }
    fn reset(&mut self, seed: u64) -> Result<funnel_core::AugmentedState, Diverged> {
        self.seed = seed;
        self.steps = 0;
        if seed.is_multiple_of(7) {
            return Err(Diverged);
        }
        self.inner.reset(seed).map_err(|_| Diverged)
    }
    fn execute(&mut self, skill: &Skill) -> Result<funnel_core::Transition, Diverged> {
        self.steps += 1;
        if self.seed.is_multiple_of(5) && self.steps == 2 {
            return Err(Diverged);
        }
        let mut t = self.inner.execute(skill).map_err(|_| Diverged)?;
        if self.seed.is_multiple_of(11) && self.steps == 3 {
            t.next.pose[0] = f64::NAN;
        }
        Ok(t)
    }
}

#[test]
fn environment_errors_end_episodes_as_recorded_failures() {
    let factory = || {
        Ok(Flaky {
            inner: ToyEnv::default(),
            seed: 0,
            steps: 0,
        })
    };
    let mut t = trainer(params(2).training_episodes(10).checkpoint_every(10));
    t.run(&factory, &mut NoObserver).unwrap();
    let errors = |records: &[recovery::EpisodeRecord]| {
        records
            .iter()
            .filter(|r| matches!(r.end, recovery::EpisodeEnd::EnvironmentError { .. }))
            .count()
    };
    assert!(errors(t.exploration()) > 0);
    let last = &t.checkpoints().last().unwrap().evaluation;
    assert!(last.environment_errors() > 0);
    assert!(
        t.experiences()
            .iter()
            .all(|e| e.z_next.first_non_finite().is_none())
    );
    let failed = t
        .exploration()
        .iter()
        .find(|r| matches!(r.end, recovery::EpisodeEnd::EnvironmentError { .. }))
        .unwrap();
    assert!(!failed.success());
    let recovery::EpisodeEnd::EnvironmentError { message } = &failed.end else {
        unreachable!()
    };
    assert!(
        message.contains("diverged") || message.contains("not finite"),
        "{message}"
    );
}

#[test]
fn mismatched_environment_is_a_typed_error() {
    let mut demo = demonstration();
    for s in &mut demo {
        s.goal.push(0.0);
    }
    let mut t = Trainer::new(params(0).check().unwrap(), demo).unwrap();
    let err = t.run(&ToyEnv::factory, &mut NoObserver).unwrap_err();
    assert!(
        matches!(err, RecoveryError::InvalidDemonstration { .. }),
        "{err}"
    );
}

#[test]
fn observer_sees_every_step_and_episode() {
    let p = params(9)
        .exploration_episodes(10)
        .training_episodes(6)
        .checkpoint_every(4)
        .evaluation_episodes(8)
        .validation_episodes(5);
    let mut t = trainer(p);
    let mut steps = Vec::new();
    let (mut episodes, mut updates, mut checkpoints, mut demo) = (0, 0, 0, 0);
    t.run(&ToyEnv::factory, &mut |e: &Event<'_>| match e {
        Event::StepStarted { step } => steps.push(*step),
        Event::EpisodeFinished { .. } => episodes += 1,
        Event::ModelUpdated { .. } => updates += 1,
        Event::CheckpointEvaluated { .. } => checkpoints += 1,
        Event::DemonstrationEvaluated { .. } => demo += 1,
        _ => {}
    })
    .unwrap();
    // Checkpoints at 0, 4 and 6 (the end) training episodes.
    assert_eq!(checkpoints, 3);
    assert_eq!(demo, 1);
    assert_eq!(updates, 1 + 6);
    assert_eq!(episodes, 10 + 6 + 3 * (5 + 8) + 8);
    let mut want = (0..10)
        .map(|episode| Step::Explore { episode })
        .collect::<Vec<_>>();
    want.extend([
        Step::FitInitialModel,
        Step::EvaluateDemonstration,
        Step::Evaluate { checkpoint: 0 },
    ]);
    want.extend((0..4).map(|episode| Step::Train { episode }));
    want.push(Step::Evaluate { checkpoint: 1 });
    want.extend((4..6).map(|episode| Step::Train { episode }));
    want.push(Step::Evaluate { checkpoint: 2 });
    assert_eq!(steps, want);
    assert_eq!(t.next_step(), Step::Done);
    let c = t.checkpoints();
    assert_eq!(
        c.iter().map(|c| c.training_episodes).collect::<Vec<_>>(),
        vec![0, 4, 6]
    );
}

#[test]
fn reused_skills_keep_the_library_free_of_copies() {
    let radius = 0.5;
    let run = |p: TrainerParams| {
        let mut t = trainer(p);
        t.run(&ToyEnv::factory, &mut NoObserver).unwrap();
        t
    };
    let literal = run(paper_greedy(params(5).reuse_radius(None)));
    let reuse = run(paper_greedy(params(5).reuse_radius(Some(radius))));
    // No two skills with the same gripper command closer than the radius (the demonstrated
    // ones are apart by construction).
    let skills = reuse.library().skills();
    for (i, a) in skills.iter().enumerate() {
        for b in &skills[i + 1..] {
            let d = a
                .goal
                .iter()
                .zip(&b.goal)
                .map(|(x, y)| (x - y) * (x - y))
                .sum::<f64>()
                .sqrt();
            assert!(
                a.gripper != b.gripper || d > radius,
                "{} and {} are {d} apart",
                a.id,
                b.id
            );
        }
    }
    // The same seed with the literal rule makes copies (else this test would check nothing).
    let copies = literal
        .library()
        .recoveries()
        .iter()
        .filter(|s| {
            literal
                .library()
                .find_similar(&s.goal, s.gripper, radius)
                .is_some_and(|other| other != s.id)
        })
        .count();
    assert!(copies > 0, "the literal run made no copies");
    assert!(reuse.library().len() < literal.library().len());
    // And reuse still learns the task.
    let last = reuse.success_curve().last().unwrap().1;
    assert!(last >= 0.9, "final success {last}");
}

#[test]
fn a_failing_factory_is_a_typed_error() {
    use recovery::toy::ToyError;
    // Fails at once: the run's own environment.
    let mut t = trainer(params(0));
    let err = t
        .run(&|| Err::<ToyEnv, _>(ToyError), &mut NoObserver)
        .unwrap_err();
    assert!(matches!(err, RecoveryError::Factory { .. }), "{err}");
    // Fails for the evaluation workers only: the step that evaluates reports it, and the
    // trainer is left as it was (the exploration it did is kept).
    let mut t = trainer(params(0));
    let mut env = ToyEnv::default();
    let fail = || Err::<ToyEnv, _>(ToyError);
    let mut seen = None;
    for _ in 0..200 {
        match t.step(&mut env, &fail, &mut NoObserver) {
            Ok(Step::Done) => break,
            Ok(_) => {}
            Err(e) => {
                seen = Some(e);
                break;
            }
        }
    }
    let err = seen.expect("an evaluation must have needed the factory");
    assert!(err.to_string().contains("factory"), "{err}");
    assert_eq!(t.exploration().len(), 30);
}

/// The steps a run takes are the steps its configuration counts, with and without the
/// demonstration's evaluation, and `steps_done` follows them one by one.
#[test]
fn total_steps_counts_every_step_of_a_run() {
    for demo in [true, false] {
        let mut p = params(5);
        p.training_episodes = 3;
        p.checkpoint_every = 2;
        p.evaluation_episodes = 2;
        p.evaluate_demonstration = demo;
        let mut t = trainer(p);
        let total = t.config().total_steps();
        let mut steps = 0;
        while t.next_step() != Step::Done {
            assert_eq!(t.steps_done(), steps);
            t.step(&mut ToyEnv::default(), &ToyEnv::factory, &mut NoObserver)
                .unwrap();
            steps += 1;
        }
        assert_eq!((t.steps_done(), steps), (total, total), "demo {demo}");
    }
}
