//! Validated deployment (`TrainerParams::validation_episodes`) on the toy environment.

use recovery::toy::{ToyEnv, demonstration};
use recovery::{
    Checkpoint, EpisodeRecord, NoObserver, Phase, Trainer, TrainerParams, environment_seed,
};

fn params(seed: u64, validation: usize) -> TrainerParams {
    TrainerParams::default()
        .seed(seed)
        .exploration_episodes(20)
        .training_episodes(40)
        .checkpoint_every(10)
        .evaluation_episodes(20)
        .validation_episodes(validation)
}

fn run(p: TrainerParams) -> Trainer {
    let mut t = Trainer::new(p.check().unwrap(), demonstration()).unwrap();
    t.run(&ToyEnv::factory, &mut NoObserver).unwrap();
    t
}

/// What an evaluation episode did, without the phase (which names its checkpoint).
fn outcome(r: &EpisodeRecord) -> String {
    format!(
        "{:?} {:?} {} {}",
        r.skills, r.end, r.total_reward, r.duration
    )
}

fn outcomes(c: &Checkpoint) -> Vec<String> {
    c.evaluation.episodes.iter().map(outcome).collect()
}

fn successes(c: &Checkpoint) -> usize {
    c.validation.as_ref().unwrap().successes()
}

/// Each checkpoint deploys its fitted model when that succeeds in at least as many validation
/// episodes as the model deployed before it, else keeps that model; a kept model's evaluation
/// repeats the episodes of the checkpoint that fitted it (the greedy policy is deterministic
/// and every checkpoint faces the same evaluation episodes).
#[test]
fn a_checkpoint_deploys_its_fitted_model_only_when_it_validates_at_least_as_well() {
    let mut kept = 0;
    for seed in 0..6 {
        let t = run(params(seed, 4));
        let cs = t.checkpoints();
        assert_eq!(cs.len(), 5);
        assert_eq!(cs[0].deployed, Some(0));
        for k in 1..cs.len() {
            let before = cs[k - 1].deployed_checkpoint();
            let keeps = successes(&cs[before]) > successes(&cs[k]);
            let want = if keeps { before } else { k };
            assert_eq!(cs[k].deployed, Some(want), "seed {seed}, checkpoint {k}");
            if keeps {
                kept += 1;
                assert_eq!(outcomes(&cs[k]), outcomes(&cs[before]), "seed {seed}, {k}");
            }
        }
        let last = cs[cs.len() - 1].deployed_checkpoint();
        let deployed = t.deployed_model().unwrap().to_ron().unwrap();
        let fitted = t.model().unwrap().to_ron().unwrap();
        assert_eq!(deployed == fitted, last == cs.len() - 1, "seed {seed}");
    }
    assert!(
        kept > 0,
        "no checkpoint kept an earlier model: the test shows nothing"
    );
}

/// Validation episodes are not training data: the training episodes, experiences and fitted
/// models of a run are those of the same run without validation, and without validation every
/// checkpoint evaluates its own fitted model.
#[test]
fn validation_changes_which_model_is_evaluated_and_nothing_the_learner_sees() {
    let with = run(params(3, 4));
    let without = run(params(3, 0));
    assert_eq!(with.experiences(), without.experiences());
    assert_eq!(with.training(), without.training());
    assert_eq!(with.library(), without.library());
    assert_eq!(
        with.model().unwrap().to_ron().unwrap(),
        without.model().unwrap().to_ron().unwrap()
    );
    assert_eq!(
        without.deployed_model().unwrap().to_ron().unwrap(),
        without.model().unwrap().to_ron().unwrap()
    );
    for (a, b) in with.checkpoints().iter().zip(without.checkpoints()) {
        assert_eq!((b.validation.as_ref(), b.deployed), (None, None));
        if a.deployed_checkpoint() == a.index {
            assert_eq!(outcomes(a), outcomes(b), "checkpoint {}", a.index);
        }
        let v = a.validation.as_ref().unwrap();
        assert_eq!(v.episodes.len(), 4);
        assert!(v.episodes.iter().all(|e| e.phase
            == Phase::Validation {
                checkpoint: a.index
            }));
    }
    let seeds = |phase: Phase, n: usize| (0..n).map(move |i| environment_seed(3, phase, i));
    let evaluation: Vec<u64> = seeds(Phase::Evaluation { checkpoint: 0 }, 20).collect();
    let mut validation = seeds(Phase::Validation { checkpoint: 0 }, 4);
    assert!(
        validation.all(|s| !evaluation.contains(&s)),
        "a validation episode repeats an evaluation episode"
    );
    assert_eq!(
        environment_seed(3, Phase::Validation { checkpoint: 2 }, 1),
        environment_seed(3, Phase::Validation { checkpoint: 0 }, 1),
        "checkpoints do not face the same validation episodes"
    );
}

/// A run state whose checkpoints hold validations or a deployed model that its parameters do
/// not ask for is refused, and so is one with validated checkpoints and no deployed model.
#[test]
fn a_run_state_whose_validation_does_not_fit_its_parameters_is_refused() {
    let t = run(params(1, 3));
    let text = t.save().unwrap();
    assert!(
        text.contains("validation_episodes: 3"),
        "no field in the state"
    );
    let reloaded = Trainer::load(&text).unwrap();
    assert_eq!(reloaded.save().unwrap(), text);
    let off = text.replace("validation_episodes: 3", "validation_episodes: 0");
    let err = Trainer::load(&off).unwrap_err().to_string();
    assert!(err.contains("no validated checkpoint"), "{err}");
    let cut = off.find("deployed: Some(\"").unwrap();
    let off = format!("{}deployed: None,\n)", &off[..cut]);
    let err = Trainer::load(&off).unwrap_err().to_string();
    assert!(err.contains("checkpoint 0"), "{err}");
    let cut = text.find("deployed: Some(\"").unwrap();
    let without = format!("{}deployed: None,\n)", &text[..cut]);
    let err = Trainer::load(&without).unwrap_err().to_string();
    assert!(err.contains("deployed model"), "{err}");
}
