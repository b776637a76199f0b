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
    }
    assert!(
        kept > 0,
        "no checkpoint kept an earlier model: the test shows nothing"
    );
}

/// Validation episodes are experience: each checkpoint's are fresh episodes of its own
/// stream (never an evaluation's, never another checkpoint's), and the model learns from
/// them; they come on top of the training episodes. Without validation every checkpoint
/// evaluates its own fitted model.
#[test]
fn validation_episodes_are_fresh_experience_beside_the_training_episodes() {
    let with = run(params(3, 4));
    let without = run(params(3, 0));
    assert_eq!((with.training().len(), without.training().len()), (40, 40));
    // Checkpoint 0 (the initial model) is the same; the validations' data change the rest.
    let first = |t: &Trainer| outcomes(&t.checkpoints()[0]);
    assert_eq!(first(&with), first(&without));
    assert_ne!(with.experiences().len(), without.experiences().len());
    assert_eq!(
        without.deployed_model().unwrap().to_ron().unwrap(),
        without.model().unwrap().to_ron().unwrap()
    );
    let mut validation_seeds = Vec::new();
    for (a, b) in with.checkpoints().iter().zip(without.checkpoints()) {
        assert_eq!((b.validation.as_ref(), b.deployed), (None, None));
        assert_eq!(a.training_episodes, b.training_episodes);
        let v = a.validation.as_ref().unwrap();
        assert_eq!(v.episodes.len(), 4);
        for (k, e) in v.episodes.iter().enumerate() {
            let phase = Phase::Validation {
                checkpoint: a.index,
            };
            assert_eq!((e.phase, e.episode), (phase, 4 * a.index + k));
            validation_seeds.push(environment_seed(3, phase, e.episode));
        }
    }
    // The model learned from every exploration, training and validation episode.
    let records = with.exploration().iter().chain(with.training()).chain(
        with.checkpoints()
            .iter()
            .flat_map(|c| &c.validation.as_ref().unwrap().episodes),
    );
    let executed: usize = records.map(|r| r.skills.len()).sum();
    assert_eq!(with.experiences().len(), executed);
    let evaluation: Vec<u64> = (0..20)
        .map(|i| environment_seed(3, Phase::Evaluation { checkpoint: 0 }, i))
        .collect();
    assert!(
        validation_seeds.iter().all(|s| !evaluation.contains(s)),
        "a validation episode repeats an evaluation episode"
    );
    let mut distinct = validation_seeds.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(
        distinct.len(),
        5 * 4,
        "a validation episode repeats another"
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
