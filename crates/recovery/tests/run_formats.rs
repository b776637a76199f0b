//! Run states of every format version (`recovery::formats`), each from a small fixture that
//! the last build writing that version wrote: the toy task (seed 3, 6 exploration and 4
//! training episodes, a checkpoint every 2, 3 evaluation episodes, `p_gen` 0.5, `h` 0.2),
//! saved after two training episodes. Each loads with its parameters where they are now and
//! runs to its end; the newest equals the same run made with this build.

use funnel_core::{FunnelParams, SkillId};
use recovery::toy::{ToyEnv, demonstration};
use recovery::{NoObserver, RUN_FORMAT_VERSION, SkillOrigin, Trainer, TrainerParams};

/// The fixtures' parameters as this build names them.
fn fixture_params() -> TrainerParams {
    TrainerParams::default()
        .seed(3)
        .exploration_episodes(6)
        .training_episodes(4)
        .checkpoint_every(2)
        .evaluation_episodes(3)
        .p_gen(0.5)
        .successor_threshold(0.2)
}

/// The same run made with this build, up to two training episodes.
fn made_now(p: TrainerParams) -> Trainer {
    let mut t = Trainer::new(p.check().unwrap(), demonstration()).unwrap();
    let mut env = ToyEnv::default();
    while t.training().len() < 2 {
        t.step(&mut env, &ToyEnv::factory, &mut NoObserver).unwrap();
    }
    t
}

/// Loads `text`, checks its parameters, and runs it to its end (3 checkpoints).
fn loads_and_finishes(text: &str, want: &TrainerParams) -> Trainer {
    let mut t = Trainer::load(text).unwrap();
    assert_eq!(t.config().params(), want);
    assert_eq!(t.training().len(), 2);
    t.run(&ToyEnv::factory, &mut NoObserver).unwrap();
    assert_eq!(t.success_curve().len(), 3);
    t
}

/// The file with a retired value its build wrote replaced by the kept one (in its parameters
/// and its models), after checking that the original is refused by name.
fn with_kept(text: &str, retired: &str, kept: &str) -> String {
    let e = Trainer::load(text).err().unwrap().to_string();
    assert!(e.contains(&format!("`{retired}`")), "{e}");
    text.replace(retired, kept)
}

/// Version 1 (commit 49f531a, the last to write it): `p_gen` and `h` inside `funnel`, no
/// retry values (read as 0), no validation (read as 0).
#[test]
fn a_version_1_run_state_resumes() {
    let v1 = include_str!("data/run-v1.ron");
    assert!(v1.contains("format_version: 1,"));
    let funnel = FunnelParams::default().greedy_retry_values(0);
    let want = fixture_params().funnel(funnel).validation_episodes(0);
    loads_and_finishes(v1, &want);
}

/// Version 2, written by an older build, each skill's origin inside the skill and its model
/// a version 1 model file: it loads with `p_gen` and `h` where they are now, equals the same
/// run made with this build up to that point (but for the greedy values of that build's
/// rule, `Returns`, retired since: the next update refits them), and ends as that build's
/// run ended (3 checkpoints at 1.0, 6 skills).
#[test]
fn a_version_2_run_state_resumes() {
    let v2 = include_str!("data/run-v2.ron");
    let v2 = with_kept(v2, "greedy_prior: Returns", "greedy_prior: GreedyReturns");
    let funnel = FunnelParams::default().greedy_retry_values(0);
    let want = fixture_params().funnel(funnel).validation_episodes(0);
    let old = Trainer::load(&v2).unwrap();
    assert!(matches!(
        old.library().origin(SkillId(4)),
        Some(SkillOrigin::Recovery { .. })
    ));
    let without_greedy = |t: &Trainer| -> String {
        let text = t.save().unwrap();
        let lines = text.split("\\n").filter(|l| !l.contains("q_greedy"));
        lines.collect::<Vec<_>>().join("\\n")
    };
    assert_eq!(
        without_greedy(&old),
        without_greedy(&made_now(want.clone()))
    );
    let old = loads_and_finishes(&v2, &want);
    assert_eq!(old.success_curve(), [(0, 1.0), (2, 1.0), (4, 1.0)]);
    assert_eq!(old.library().len(), 6);
}

/// Version 3 (commit aa369d1, the last to write it): `p_gen` and `h` at the top
/// level, retry values written (1, the default then too), no validation (read as 0).
#[test]
fn a_version_3_run_state_resumes() {
    let v3 = include_str!("data/run-v3.ron");
    assert!(v3.contains("format_version: 3,"));
    assert!(v3.contains("greedy_retry_values: 1,"));
    loads_and_finishes(v3, &fixture_params().validation_episodes(0));
}

/// Version 4 (commit cce5abc, 3 validation episodes): the same learner as this build's, so
/// the loaded run equals the one this build makes, and both end alike.
#[test]
fn a_version_4_run_state_resumes() {
    let v4 = include_str!("data/run-v4.ron");
    assert!(v4.contains("format_version: 4,"));
    let want = fixture_params().validation_episodes(3);
    let mut now = made_now(want.clone());
    let old = Trainer::load(v4).unwrap();
    assert_eq!(old.save().unwrap(), now.save().unwrap());
    let old = loads_and_finishes(v4, &want);
    now.run(&ToyEnv::factory, &mut NoObserver).unwrap();
    assert_eq!(old.save().unwrap(), now.save().unwrap());
}

/// This build writes version 5, every field; a newer version is refused.
#[test]
fn this_build_writes_the_current_version_and_refuses_a_newer_one() {
    let text = made_now(fixture_params()).save().unwrap();
    let current = format!("format_version: {RUN_FORMAT_VERSION},");
    assert!(text.contains(&current), "{text}");
    assert!(text.contains("greedy_retry_values: 1,"), "{text}");
    assert!(text.contains("validation_episodes: 50,"), "{text}");
    let newer = text.replacen(&current, "format_version: 6,", 1);
    let err = Trainer::load(&newer).unwrap_err().to_string();
    assert!(err.contains("read it with that build"), "{err}");
}
