//! Pictures of the tasks (feature `renderer`; headless EGL).
#![cfg(feature = "renderer")]

use experiments::picture::{FilmstripError, FilmstripOptions, filmstrip_from_run, task_pictures};
use experiments::protocol::{Cell, Condition, Experiment, run_cell};
use experiments::task::RobotKind;
use experiments::task::Task;
use recovery::TrainerParams;

#[test]
fn task_pictures_show_a_scene() {
    let dir = std::env::temp_dir().join(format!("experiments-pictures-{}", std::process::id()));
    let task = Task::named("maze").unwrap();
    let file =
        std::env::temp_dir().join(format!("experiments-pictures-{}.png", std::process::id()));
    std::fs::write(&file, "x").unwrap();
    let e = task_pictures(&task, &file).unwrap_err().to_string();
    assert!(e.contains("names a file, not a folder"), "{e}");
    assert_eq!(
        std::fs::read(&file).unwrap(),
        b"x",
        "the file is left alone"
    );
    let _ = std::fs::remove_file(&file);
    let files = task_pictures(&task, &dir).unwrap();
    assert_eq!(files.len(), 2);
    for f in files {
        let bytes = std::fs::read(&f).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{}", f.display());
        // Not a blank frame: a decoded picture has many distinct colours. A PNG of a uniform
        // 640 x 480 image compresses to a few kB; a scene does not.
        assert!(
            bytes.len() > 10_000,
            "{}: {} bytes",
            f.display(),
            bytes.len()
        );
    }
}

/// A tiny Maze run on disk (3 exploration episodes, 1 training episode, 2 evaluation
/// episodes per checkpoint): a couple of seconds.
fn tiny_run(dir: &std::path::Path) -> std::path::PathBuf {
    let exp = Experiment {
        tasks: vec!["maze".into()],
        robot: RobotKind::Floating,
        conditions: vec![Condition::ContactModes],
        runs: 1,
        seed: 4,
        params: TrainerParams {
            exploration_episodes: 3,
            checkpoint_every: 1,
            evaluation_episodes: 2,
            evaluate_demonstration: false,
            ..TrainerParams::default()
        },
        training_episodes: vec![1],
        sweep: vec![],
        task_fingerprints: vec![
            Task::named("maze")
                .unwrap()
                .fingerprint(RobotKind::Floating)
                .unwrap(),
        ],
    };
    let cell = Cell {
        task: 0,
        setting: 0,
        condition: Condition::ContactModes,
        run: 0,
    };
    let _ = std::fs::remove_dir_all(dir);
    exp.claim(dir).unwrap();
    run_cell(&exp, &cell, &Task::named("maze").unwrap(), dir, &|_, _| {}).unwrap();
    dir.join("runs").join(exp.cell_name(&cell))
}

#[test]
fn a_filmstrip_replays_a_recorded_evaluation_episode() {
    let dir = std::env::temp_dir().join(format!("experiments-filmstrip-{}", std::process::id()));
    let run = tiny_run(&dir);
    let (w, h) = (160, 120);
    let opts = FilmstripOptions {
        episode: Some(1),
        frame_size: (w, h),
        ..FilmstripOptions::default()
    };
    // The replay reproduces the recorded skills and outcome (it is checked inside).
    let (strip, ep) = filmstrip_from_run(&run, &opts).unwrap();
    assert_eq!((ep.checkpoint, ep.episode, ep.replayed), (1, 1, 1));
    assert!(!ep.steps.is_empty());
    // A frame for the start and one per skill, left to right, 8 pixels apart.
    let n = ep.steps.len() as u32 + 1;
    assert_eq!(strip.width, n * w + 8 * (n - 1));
    assert!(strip.height > h, "a caption band below the frames");
    let png = dir.join("strip.png");
    strip.save_png(&png).unwrap();
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");

    // The search: an episode that reached the goal with a generated skill, or a clear "none".
    match filmstrip_from_run(
        &run,
        &FilmstripOptions {
            frame_size: (w, h),
            ..FilmstripOptions::default()
        },
    ) {
        Ok((_, ep)) => assert!(ep.success && ep.steps.iter().any(|s| s.is_generated())),
        Err(FilmstripError::NotFound { episodes, .. }) => assert_eq!(episodes, 2),
        Err(e) => panic!("{e}"),
    }

    // Frames beyond the offscreen buffer, or nothing to search: refused before any replay.
    for (frame_size, max_search) in [((5000, 3), 30), ((0, 100), 30), ((160, 120), 0)] {
        let e = filmstrip_from_run(
            &run,
            &FilmstripOptions {
                frame_size,
                max_search,
                ..opts.clone()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("frames are 1x1 to 640x480"), "{e}");
    }
    // Another task, or the same task changed since the run, is refused before any replay.
    let e = filmstrip_from_run(
        &run,
        &FilmstripOptions {
            task: Some(Task::named("drawer").unwrap()),
            ..opts.clone()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("is a `maze` run; the task given is `drawer`"),
        "{e}"
    );
    let maze = experiments::task::tasks_dir().join("maze.ron");
    let text = std::fs::read_to_string(&maze).unwrap();
    let changed = text.replacen("time_limit_s: 60.0", "time_limit_s: 50.0", 1);
    assert_ne!(changed, text);
    let e = filmstrip_from_run(
        &run,
        &FilmstripOptions {
            task: Some(Task::parse(&maze, &changed).unwrap()),
            ..opts.clone()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("was run with another `maze` task"), "{e}");

    // Bad input names the file.
    let model = run.join("model-checkpoint-1.ron");
    std::fs::write(&model, "ModelFile( oops").unwrap();
    let e = filmstrip_from_run(&run, &opts).unwrap_err().to_string();
    assert!(e.contains(&model.display().to_string()), "{e}");
    let e = filmstrip_from_run(
        &run,
        &FilmstripOptions {
            checkpoint: Some(0),
            episode: Some(7),
            ..opts.clone()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no evaluation episode 7"), "{e}");
    std::fs::remove_file(run.join("state.ron")).unwrap();
    let e = filmstrip_from_run(&run, &opts).unwrap_err().to_string();
    assert!(e.contains("state.ron"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
