//! The shipped tasks: they load, the noise-free demonstration reaches the goal, and a seeded
//! batch of noisy episodes gives the same outcomes twice (on different thread counts).

use std::path::Path;

use experiments::calibrate::calibrate;
use experiments::task::{Task, TaskError};

const TASKS: [&str; 3] = ["maze", "keyhole", "drawer"];

#[test]
fn noise_free_demonstrations_reach_the_goal() {
    for name in TASKS {
        let task = Task::named(name).unwrap().with_noise(0.0).unwrap();
        let out = calibrate(|| task.floating_env(), 1, 0).unwrap();
        assert!(out[0].success, "{name}: {:?}", out[0]);
    }
}

#[test]
fn seeded_noisy_batches_repeat_exactly_on_any_thread_count() {
    for name in TASKS {
        let task = Task::named(name).unwrap();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| calibrate(|| task.floating_env(), 12, 5).unwrap())
        };
        let a = run(1);
        let b = run(2);
        assert_eq!(a, b, "{name}");
        // The noise really acts: not every episode ends in the same state.
        assert!(a.windows(2).any(|w| w[0].final_s != w[1].final_s));
    }
}

#[test]
fn bad_task_files_name_the_field() {
    let p = Path::new("bad.ron");
    let base = std::fs::read_to_string(experiments::task::tasks_dir().join("maze.ron")).unwrap();
    let cases = [
        (
            base.replace("time_limit_s: 60.0", "time_limit_s: -1.0"),
            "time_limit_s",
        ),
        (
            base.replace("(index: 1, min: Some(41.0))", "(index: 9, min: Some(41.0))"),
            "index",
        ),
        (
            base.replace("demonstration: [", "demonstration: [] , unused: ["),
            "unused",
        ),
    ];
    for (text, field) in cases {
        let err = Task::parse(p, &text).unwrap_err();
        assert!(err.to_string().contains(field), "{field}: {err}");
    }
    assert!(matches!(
        Task::parse(p, "(name: \"x\""),
        Err(TaskError::Parse { .. })
    ));
    assert!(Task::named("maze").unwrap().with_noise(f64::NAN).is_err());
}
