//! Property tests of every parser a user's file or argument reaches: task files, experience
//! logs, model files, skill libraries, run states and the sweep's `--set`. Each is fed valid
//! text damaged by random edits (deletions, truncations, insertions of extreme numbers,
//! brackets, quotes, a byte-order mark, made-up fields); it may refuse the text, it must not
//! panic. The cases are drawn from a fixed seed, so the test is deterministic and bounded
//! (a few seconds in a release build).

use std::path::Path;

use experiments::log::{parse_csv, to_csv};
use experiments::sweep::parse_set;
use experiments::task::{Task, tasks_dir};
use funnel_core::synthetic::ChainSpec;
use funnel_core::{FunnelModel, FunnelParams};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use rand::SeedableRng;
use recovery::toy::{ToyEnv, demonstration};
use recovery::{NoObserver, SkillLibrary, Trainer, TrainerParams};

/// One random edit of a text, at a position given as a fraction of its length.
#[derive(Clone, Debug)]
enum Edit {
    Delete(f64, usize),
    Insert(f64, String),
    Truncate(f64),
}

fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("NaN".to_string()),
        Just("inf".to_string()),
        Just("-1e308".to_string()),
        Just("1e400".to_string()),
        Just("18446744073709551615".to_string()),
        Just("-9223372036854775809".to_string()),
        Just("(".to_string()),
        Just(")".to_string()),
        Just("[".to_string()),
        Just("]".to_string()),
        Just(",".to_string()),
        Just("\"".to_string()),
        Just("Some(".to_string()),
        Just("None".to_string()),
        Just("\u{feff}".to_string()),
        Just("\n".to_string()),
        Just(":".to_string()),
        "[a-z_]{1,10}",
        "-?[0-9]{1,22}(\\.[0-9]{1,6})?",
        "[a-z_]{1,8}: -?[0-9]{1,4}",
    ]
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (0.0..1.0f64, 1usize..40).prop_map(|(p, n)| Edit::Delete(p, n)),
        (0.0..1.0f64, token()).prop_map(|(p, t)| Edit::Insert(p, t)),
        (0.0..1.0f64).prop_map(Edit::Truncate),
    ]
}

fn damaged(base: &str, edits: &[Edit]) -> String {
    let mut chars: Vec<char> = base.chars().collect();
    for e in edits {
        let at = |p: f64, len: usize| ((p * len as f64) as usize).min(len);
        match e {
            Edit::Delete(p, n) => {
                let i = at(*p, chars.len());
                let j = (i + n).min(chars.len());
                chars.drain(i..j);
            }
            Edit::Insert(p, t) => {
                let i = at(*p, chars.len());
                chars.splice(i..i, t.chars());
            }
            Edit::Truncate(p) => chars.truncate(at(*p, chars.len())),
        }
    }
    chars.into_iter().collect()
}

fn config() -> Config {
    Config {
        cases: 256,
        rng_seed: RngSeed::Fixed(20261215),
        failure_persistence: None,
        ..Config::default()
    }
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec(edit(), 1..6)
}

fn model_text() -> String {
    let data = ChainSpec {
        skills: 3,
        ..ChainSpec::default()
    }
    .experiences(150, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
    let config = FunnelParams::default().check().unwrap();
    FunnelModel::fit(&data, &config)
        .unwrap()
        .0
        .to_ron()
        .unwrap()
}

fn log_text() -> String {
    let data = ChainSpec {
        skills: 2,
        ..ChainSpec::default()
    }
    .experiences(6, &mut rand_chacha::ChaCha8Rng::seed_from_u64(6));
    to_csv(&data)
}

fn run_text() -> String {
    let params = TrainerParams {
        exploration_episodes: 4,
        training_episodes: 1,
        checkpoint_every: 1,
        evaluation_episodes: 1,
        ..TrainerParams::default()
    };
    let mut t = Trainer::new(params.check().unwrap(), demonstration()).unwrap();
    for _ in 0..6 {
        t.step(&mut ToyEnv::default(), &ToyEnv::factory, &mut NoObserver)
            .unwrap();
    }
    t.save().unwrap()
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn task_files_never_panic(which in 0usize..3, edits in edits()) {
        let name = ["maze", "keyhole", "drawer"][which];
        let path = tasks_dir().join(format!("{name}.ron"));
        let text = std::fs::read_to_string(&path).unwrap();
        let _ = Task::parse(&path, &damaged(&text, &edits));
    }

    #[test]
    fn experience_logs_never_panic(edits in edits()) {
        let _ = parse_csv(Path::new("log.csv"), &damaged(&log_text(), &edits));
    }

    #[test]
    fn sweep_sets_never_panic(arg in "[a-z_.=,0-9 ()\\-]{0,40}") {
        let _ = parse_set(&arg);
    }
}

proptest! {
    #![proptest_config(Config { cases: 64, ..config() })]

    #[test]
    fn model_files_never_panic(edits in edits()) {
        thread_local!(static BASE: String = model_text());
        BASE.with(|base| {
            let _ = FunnelModel::from_ron(&damaged(base, &edits));
        });
    }

    #[test]
    fn run_states_and_libraries_never_panic(edits in edits()) {
        thread_local!(static BASE: String = run_text());
        BASE.with(|base| {
            let text = damaged(base, &edits);
            let _ = Trainer::load(&text);
            let _ = SkillLibrary::from_ron(&text);
        });
    }
}
