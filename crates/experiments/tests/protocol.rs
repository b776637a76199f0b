//! The protocol on disk: summary rows, reruns that skip finished runs, refusal of a different
//! experiment in the same folder, resume after an interruption, and shards that add up.

use std::path::{Path, PathBuf};

use experiments::protocol::{
    Cell, Condition, Experiment, ProtocolError, SUMMARY_HEADER, SUMMARY_HEADER_V0, run_cell,
    write_summary,
};
use experiments::task::{RobotKind, Task};
use recovery::{NoObserver, Step, Trainer, TrainerParams};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "experiments-protocol-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A tiny experiment on the Maze: 3 exploration episodes, 2 training episodes, a checkpoint
/// every episode, 3 evaluation and 2 validation episodes, 2 runs, both conditions.
fn tiny() -> Experiment {
    let params = TrainerParams {
        exploration_episodes: 3,
        checkpoint_every: 1,
        evaluation_episodes: 3,
        validation_episodes: 2,
        ..TrainerParams::default()
    };
    Experiment {
        tasks: vec!["maze".into()],
        robot: RobotKind::Floating,
        conditions: vec![Condition::ContactModes, Condition::NoContactModes],
        runs: 2,
        seed: 9,
        params,
        training_episodes: vec![2],
        sweep: vec![],
        task_fingerprints: vec![],
    }
}

fn run_all(exp: &Experiment, cells: &[Cell], dir: &Path) {
    let task = Task::named("maze").unwrap();
    exp.claim(dir).unwrap();
    for c in cells {
        run_cell(exp, c, &task, dir, &|_, _| {}).unwrap();
    }
    write_summary(exp, dir).unwrap();
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap()
}

/// A results folder of an older build (tests/data/experiment-v0.ron, the floating paper
/// results of commit 3742d6d, whose `successor_threshold` and `p_gen` sit inside `funnel`) is
/// read with their values where they are now; claiming it for the same experiment rewrites it
/// in this build's form, claiming it for another is refused. (That build's greedy rule,
/// `Returns`, was retired since: the fixture says `GreedyReturns`, and with `Returns` it is
/// refused by name.)
#[test]
fn an_older_builds_experiment_file_is_read_and_claimed() {
    let committed = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/experiment-v0.ron");
    let old = read(Path::new(committed));
    let retired = tmp("older-retired");
    std::fs::create_dir_all(&retired).unwrap();
    let returns = old.replacen("greedy_prior: GreedyReturns", "greedy_prior: Returns", 1);
    std::fs::write(retired.join("experiment.ron"), returns).unwrap();
    let e = Experiment::read(&retired).unwrap_err().to_string();
    assert!(e.contains("`greedy_prior: Returns`"), "{e}");
    let old = old.replacen("p_gen: 0.1,", "p_gen: 0.3,", 1).replacen(
        "successor_threshold: 0.1,",
        "successor_threshold: 0.2,",
        1,
    );
    let d = tmp("older");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("experiment.ron"), &old).unwrap();
    let exp = Experiment::read(&d).unwrap();
    assert_eq!(
        (exp.params.p_gen, exp.params.successor_threshold),
        (0.3, 0.2)
    );
    assert_eq!(
        (exp.tasks.len(), exp.runs, exp.params.funnel.eps_s),
        (3, 10, 2.0)
    );
    let mut other = exp.clone();
    other.params.p_gen = 0.1;
    assert!(matches!(
        other.claim(&d),
        Err(ProtocolError::Mismatch { .. })
    ));
    exp.claim(&d).unwrap();
    let now = read(&d.join("experiment.ron"));
    assert_ne!(now, old);
    // Version 1, every field written: a file without a version is version 0.
    assert!(!old.contains("format_version"));
    assert!(now.contains("format_version: 1,"), "{now}");
    for field in [
        "sweep: []",
        "task_fingerprints: [",
        "greedy_retry_values: 0",
    ] {
        assert!(now.contains(field), "{field}: {now}");
    }
    assert_eq!(Experiment::read(&d).unwrap(), exp);
    exp.claim(&d).unwrap();
    assert_eq!(read(&d.join("experiment.ron")), now);
    let newer = now.replacen("format_version: 1,", "format_version: 2,", 1);
    std::fs::write(d.join("experiment.ron"), newer).unwrap();
    let e = Experiment::read(&d).unwrap_err().to_string();
    assert!(e.contains("read it with that build"), "{e}");
}

#[test]
fn summary_rerun_mismatch_resume_and_shards() {
    let exp = tiny();
    let a = tmp("a");
    run_all(&exp, &exp.cells(), &a);
    let summary = read(&a.join("summary.csv"));
    let lines: Vec<&str> = summary.lines().collect();
    assert_eq!(lines[0], SUMMARY_HEADER);
    timing_is_written_and_checked(&exp, &a);
    // Per run: demo, mdp at 0, mdp_recovery at 1 and 2 training episodes, the three
    // checkpoints' validations, and the demonstration with retries.
    assert_eq!(lines.len(), 1 + 4 * 8, "{summary}");
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("maze,floating,no_contact_modes,mdp_recovery,2,1,3,"))
    );
    // Same seeds in both conditions: the baselines' rows are identical.
    let row = |policy: &str, cond: &str, run: usize| {
        lines
            .iter()
            .find(|l| l.starts_with(&format!("maze,floating,{cond},{policy},0,{run},")))
            .unwrap()
            .split(',')
            .skip(5)
            .collect::<Vec<_>>()
            .join(",")
    };
    let demo = |cond: &str, run: usize| row("demo", cond, run);
    assert_eq!(demo("contact_modes", 0), demo("no_contact_modes", 0));
    let retry = |cond: &str, run: usize| row("demo_retry", cond, run);
    assert_eq!(retry("contact_modes", 1), retry("no_contact_modes", 1));

    // The robot's executions: 3 exploration, then per checkpoint the training episodes so
    // far and 2 validation episodes per validated checkpoint; nothing for the baselines.
    let rows = experiments::report::parse_summary(&summary).unwrap();
    for r in &rows {
        let c = r.cost.expect("the cost columns");
        match r.policy.as_str() {
            "demo" | "demo_retry" => assert_eq!(c.total(), 0, "{r:?}"),
            _ => {
                assert_eq!(c.episodes[0], 3, "{r:?}");
                assert_eq!(c.episodes[1], r.checkpoint, "{r:?}");
                assert!(c.probes > 0 && c.robot_time_h > 0.0, "{r:?}");
            }
        }
    }
    let at = |policy: &str, checkpoint: usize| {
        rows.iter()
            .find(|r| r.policy == policy && r.checkpoint == checkpoint && r.run == 0)
            .and_then(|r| r.cost)
            .unwrap()
    };
    // Validations add up checkpoint by checkpoint, and a validation row carries the cost of
    // its checkpoint.
    assert!(at("mdp_recovery", 2).episodes[2] >= at("mdp_recovery", 1).episodes[2]);
    assert_eq!(at("validation", 2), at("mdp_recovery", 2));
    assert!(at("mdp_recovery", 2).probes > at("mdp", 0).probes);

    // Figures from the results: Fig. 5 and Fig. 6 as PNG and SVG, not blank.
    let figs = a.join("figures");
    std::fs::create_dir_all(&figs).unwrap();
    let mut files = experiments::figures::fig5(&a, &figs).unwrap();
    files.extend(experiments::figures::fig6(&a, &figs).unwrap());
    files.extend(experiments::figures::fig_executions(&a, &figs).unwrap());
    assert_eq!(files.len(), 6, "{files:?}");
    assert!(
        files
            .iter()
            .any(|f| f.ends_with("fig_executions_floating.png"))
    );
    for f in &files {
        let len = std::fs::metadata(f).unwrap().len();
        assert!(len > 5_000, "{}: {len} bytes", f.display());
    }
    assert!(read(&figs.join("fig5_maze_floating.svg")).contains("no contact modes"));

    // A rerun skips finished runs and rewrites the same summary.
    let episodes = read(&a.join("runs/maze-floating-contact_modes-run1/episodes.csv"));
    run_all(&exp, &exp.cells(), &a);
    assert_eq!(read(&a.join("summary.csv")), summary);

    // Another experiment in the same folder is refused, and nothing there changes.
    let mut other = tiny();
    other.runs = 3;
    assert!(matches!(
        other.claim(&a),
        Err(ProtocolError::Mismatch { .. })
    ));
    assert_eq!(read(&a.join("summary.csv")), summary);

    // Resume: a run interrupted after a few steps (its state saved, as run_cell does after
    // every step) finishes with exactly the same episodes as an uninterrupted one.
    let b = tmp("b");
    exp.claim(&b).unwrap();
    let cell = Cell {
        task: 0,
        setting: 0,
        condition: Condition::ContactModes,
        run: 1,
    };
    let task = Task::named("maze").unwrap();
    let mut t = Trainer::new(
        exp.cell_params(&cell).unwrap().check().unwrap(),
        task.demonstration(),
    )
    .unwrap();
    let factory = || {
        task.floating_env()
            .map_err(experiments::task::EnvError::from)
    };
    let mut env = factory().unwrap();
    for _ in 0..6 {
        assert_ne!(t.next_step(), Step::Done);
        t.step(&mut env, &factory, &mut NoObserver).unwrap();
    }
    let cdir = b.join("runs").join(exp.cell_name(&cell));
    std::fs::create_dir_all(&cdir).unwrap();
    std::fs::write(cdir.join("state.ron"), t.save().unwrap()).unwrap();
    run_cell(&exp, &cell, &task, &b, &|_, _| {}).unwrap();
    assert_eq!(read(&cdir.join("episodes.csv")), episodes);

    // Shards 1/2 and 2/2 in one folder give the unsharded summary.
    let c = tmp("c");
    run_all(&exp, &exp.shard(1, 2), &c);
    run_all(&exp, &exp.shard(2, 2), &c);
    assert_eq!(read(&c.join("summary.csv")), summary);
}

#[test]
fn report_reads_the_summary_and_pairs_conditions() {
    use experiments::report::{parse_summary, report};
    // A summary written before the robot's executions were counted still reads.
    let text = format!(
        "{SUMMARY_HEADER_V0}\n\
         maze,floating,contact_modes,demo,0,0,10,7,0.7000,20.0\n\
         maze,floating,contact_modes,mdp,0,0,10,8,0.8000,20.0\n\
         maze,floating,contact_modes,mdp_recovery,40,0,10,10,1.0000,20.0\n\
         maze,floating,contact_modes,mdp_recovery,40,1,10,9,0.9000,20.0\n\
         maze,floating,no_contact_modes,mdp_recovery,40,0,10,8,0.8000,20.0\n\
         maze,floating,no_contact_modes,mdp_recovery,40,1,10,9,0.9000,20.0\n\
         maze,floating,contact_modes,validation,40,0,5,4,0.8000,20.0\n"
    );
    let rows = parse_summary(&text).unwrap();
    assert_eq!(rows.len(), 7);
    let r = report(&rows, None);
    // Validation rows are counted apart and change no success rate.
    assert!(
        r.contains("Evaluation episodes in this summary: 60."),
        "{r}"
    );
    assert!(r.contains("Validation episodes (which"), "{r}");
    assert!(r.contains(": 5.\n"), "{r}");
    // Final with modes: runs 1.0 and 0.9 -> 95.0 ± 7.1; paired differences +20 and 0 points.
    assert!(r.contains("95.0 ± 7.1"), "{r}");
    assert!(
        r.contains("| maze | floating | 2 | +10.0 | 14.1 | 10.0 |"),
        "{r}"
    );
    assert!(!r.contains("What the robot executed"), "{r}");
    let text = format!(
        "{SUMMARY_HEADER}\n\
         maze,floating,contact_modes,mdp,0,0,10,8,0.8000,20.0,50,0,10,200,0.500\n\
         maze,floating,contact_modes,mdp_recovery,20,0,10,10,1.0000,20.0,50,20,30,300,0.700\n\
         maze,floating,contact_modes,mdp_recovery,40,0,10,9,0.9000,20.0,50,40,50,400,0.900\n"
    );
    let r = report(&parse_summary(&text).unwrap(), None);
    assert!(
        r.contains("| maze | floating | contact_modes | 1 | 50 | 40 | 50 | 140 | 400 | 0.90 | 90.0 | 20 (100) |"),
        "{r}"
    );
    let bad = text.replace("0.700", "-1");
    assert!(parse_summary(&bad).unwrap_err().contains("robot_time_h"));
    assert!(parse_summary("task,run\n").is_err());
    assert!(
        parse_summary(&format!("{SUMMARY_HEADER}\nmaze,floating\n"))
            .unwrap_err()
            .contains(":2:")
    );
}

/// Every finished run has a `timing.ron` with the simulator's share of its wall time and its
/// physics steps by purpose, the report sums them per group, and a malformed file is an
/// error naming it.
fn timing_is_written_and_checked(exp: &Experiment, dir: &Path) {
    use experiments::protocol::Timing;
    for c in exp.cells() {
        let cdir = dir.join("runs").join(exp.cell_name(&c));
        let t = Timing::read(&cdir).unwrap();
        assert!(t.wall_s > 0.0 && t.physics_s > 0.0, "{t:?}");
        assert!(t.physics_s <= t.wall_s * t.threads as f64 + 1e-9, "{t:?}");
        // Every skill moves and every state is probed; free-space skills also settle.
        assert!(
            t.motion_steps > 0 && t.settle_steps > 0 && t.probe_steps > t.motion_steps / 10,
            "{t:?}"
        );
    }
    let report = experiments::report::timing_report(dir).unwrap();
    assert!(
        report.contains("| maze-floating-contact_modes | 2 |"),
        "{report}"
    );
    let broken = dir.join("runs").join("broken-run0");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("timing.ron"), "(wall_s: oops)").unwrap();
    let err = experiments::report::timing_report(dir)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("broken-run0") && err.contains("timing.ron"),
        "{err}"
    );
    std::fs::remove_dir_all(&broken).unwrap();
}

/// A sweep runs the grid once per setting with the same seeds: two settings that are equal
/// (written differently) give identical runs, a different one gives other runs; the summary
/// has a column per swept parameter; an interrupted sweep cell resumes to the same episodes.
#[test]
fn sweep_settings_are_paired_and_resume() {
    use experiments::sweep::{parse_set, report};
    let mut exp = tiny();
    exp.conditions = vec![Condition::ContactModes];
    exp.runs = 1;
    exp.sweep = vec![
        parse_set("reuse_radius=0.5,Some(0.5),None").unwrap(),
        parse_set("skill.speed_cm_s=5").unwrap(),
    ];
    let cells = exp.cells();
    assert_eq!(cells.len(), 3);
    let d = tmp("sweep");
    let task = Task::named("maze").unwrap();
    exp.claim(&d).unwrap();
    for c in &cells {
        let t = exp.cell_task(c, &task).unwrap();
        run_cell(&exp, c, &t, &d, &|_, _| {}).unwrap();
    }
    write_summary(&exp, &d).unwrap();
    let episodes = |s: usize| {
        read(&d.join(format!(
            "runs/maze-floating-set{s}-contact_modes-run0/episodes.csv"
        )))
    };
    assert_eq!(episodes(0), episodes(1), "equal settings, same seed");
    let summary = read(&d.join("summary.csv"));
    let header = summary.lines().next().unwrap();
    assert_eq!(
        header,
        format!("{SUMMARY_HEADER},reuse_radius,skill.speed_cm_s")
    );
    assert!(summary.lines().any(|l| l.ends_with(",None,5")), "{summary}");
    // The report pairs every setting with the default one (set0: 0.5 is the default radius
    // and 5 cm/s the default speed), so set1 differs from it by exactly 0.
    let r = report(&exp, &summary).unwrap();
    assert!(r.contains("Default setting: set0"), "{r}");
    assert!(
        r.contains("| set1: reuse_radius=Some(0.5), speed_cm_s=5 |"),
        "{r}"
    );
    assert!(r.contains("+0.0 ± 0.0 (n 1)"), "{r}");

    // Resume: set2's cell interrupted after a few steps finishes with the same episodes.
    let e = tmp("sweep-resume");
    exp.claim(&e).unwrap();
    let cell = cells[2].clone();
    let t = exp.cell_task(&cell, &task).unwrap();
    let mut trainer = Trainer::new(
        exp.cell_params(&cell).unwrap().check().unwrap(),
        t.demonstration(),
    )
    .unwrap();
    let factory = || t.floating_env().map_err(experiments::task::EnvError::from);
    let mut env = factory().unwrap();
    for _ in 0..7 {
        trainer.step(&mut env, &factory, &mut NoObserver).unwrap();
    }
    let cdir = e.join("runs").join(exp.cell_name(&cell));
    std::fs::create_dir_all(&cdir).unwrap();
    std::fs::write(cdir.join("state.ron"), trainer.save().unwrap()).unwrap();
    run_cell(&exp, &cell, &t, &e, &|_, _| {}).unwrap();
    assert_eq!(read(&cdir.join("episodes.csv")), episodes(2));
    // A sweep of other values in the same folder is refused.
    let mut other = exp.clone();
    other.sweep[0].values.pop();
    assert!(matches!(
        other.claim(&d),
        Err(ProtocolError::Mismatch { .. })
    ));
}

#[test]
fn shards_claiming_a_new_folder_at_once_agree_on_one_experiment() {
    let exp = tiny();
    let mut other = tiny();
    other.runs = 3;
    let d = tmp("claims");
    let results: Vec<(usize, Result<(), ProtocolError>)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..8)
            .map(|k| {
                let (exp, other, d) = (&exp, &other, &d);
                s.spawn(move || (k, if k % 4 == 3 { other } else { exp }.claim(d)))
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let on_disk: Experiment = Experiment::read(&d).unwrap();
    for (k, r) in results {
        let asked = if k % 4 == 3 { &other } else { &exp };
        if *asked == on_disk {
            r.unwrap();
        } else {
            assert!(
                matches!(r, Err(ProtocolError::Mismatch { .. })),
                "{k}: {r:?}"
            );
        }
    }
}

/// The process's CPU time counts the work of every thread, and the report says how busy the
/// threads were.
#[test]
fn cpu_time_counts_every_thread() {
    use experiments::report::{CommandTime, process_cpu_s};
    // A fixed amount of work, not a wall-clock span: on a loaded machine a thread may get
    // little of a core in a given span, but this work costs CPU time whenever it runs.
    let spin = || {
        let mut x = 0u64;
        for _ in 0..60_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    };
    let before = process_cpu_s().expect("getrusage works on Linux");
    std::thread::scope(|s| {
        s.spawn(spin);
        s.spawn(spin);
    });
    let used = process_cpu_s().unwrap() - before;
    // Each thread's loop takes well over 0.05 s of CPU at any optimisation level.
    assert!(used > 0.05, "{used}");
    let t = CommandTime {
        wall_s: 10.0,
        cpu_s: 18.0,
        threads: 2,
    };
    assert!((t.utilisation() - 0.9).abs() < 1e-12);
}

/// A run another process is writing (its `run.lock` held) is left alone and nothing of it is
/// written; the lock file left behind by a process that ended does not block the run.
#[test]
fn a_locked_run_is_left_alone_and_a_stale_lock_file_is_not() {
    use experiments::protocol::CellOutcome;
    use std::os::fd::AsRawFd;
    let exp = tiny();
    let dir = tmp("lock");
    exp.claim(&dir).unwrap();
    let cell = exp.cells().remove(0);
    let cdir = dir.join("runs").join(exp.cell_name(&cell));
    std::fs::create_dir_all(&cdir).unwrap();
    let task = Task::named("maze").unwrap();
    {
        // Another process's lock: an open file description of its own holds it.
        let other = std::fs::File::create(cdir.join("run.lock")).unwrap();
        // SAFETY: flock on a descriptor this block owns.
        let rc = unsafe { libc::flock(other.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        assert_eq!(rc, 0);
        let got = run_cell(&exp, &cell, &task, &dir, &|_, _| {}).unwrap();
        assert_eq!(got, CellOutcome::Locked);
        assert!(!cdir.join("state.ron").exists());
    }
    assert!(cdir.join("run.lock").exists());
    let got = run_cell(&exp, &cell, &task, &dir, &|_, _| {}).unwrap();
    assert_eq!(got, CellOutcome::Ran);
    assert!(cdir.join("done").exists());
    let got = run_cell(&exp, &cell, &task, &dir, &|_, _| {}).unwrap();
    assert_eq!(got, CellOutcome::AlreadyDone);
}

/// The longest cells start first: on the Sawyer the Drawer (2 ms, 3 training episodes) before
/// the Maze (4 ms, 2), ties in grid order; and `run_in_order` returns every result at its
/// item's index, whatever order the items ran in.
#[test]
fn the_longest_cells_start_first_and_results_keep_their_places() {
    let exp = Experiment {
        tasks: vec!["maze".into(), "drawer".into()],
        robot: RobotKind::Sawyer,
        training_episodes: vec![2, 3],
        ..tiny()
    };
    let tasks = [Task::named("maze").unwrap(), Task::named("drawer").unwrap()];
    let cells = exp.cells();
    let order = experiments::protocol::longest_first(&exp, &cells, &tasks).unwrap();
    let first: Vec<usize> = order.iter().map(|&i| cells[i].task).collect();
    assert_eq!(first, [1, 1, 1, 1, 0, 0, 0, 0]);
    assert_eq!(order[..4], [4, 5, 6, 7]);
    let cost = |i: usize| exp.cell_cost(&cells[i], &tasks[cells[i].task]).unwrap();
    // (3 exploration + 3 training + (4 checkpoints + the demonstration) x 3 + 4 checkpoints
    // x 2 validation episodes) x 60 s / 2 ms.
    assert_eq!(cost(4), 29.0 * 60.0 / 0.002);
    assert!(cost(4) > cost(0));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let squares = pool.install(|| experiments::protocol::run_in_order(&[3, 0, 2, 1], |i| i * i));
    assert_eq!(squares, [0, 1, 4, 9]);
}
