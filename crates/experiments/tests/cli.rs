//! The command line and the experience-log format, end to end.

use std::path::{Path, PathBuf};
use std::process::Command;

use experiments::log::{LogError, parse_csv, read_experiences, to_csv, write_atomic};
use funnel_core::synthetic::ChainSpec;
use funnel_core::{FunnelModel, Terminal};
use rand::SeedableRng;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("experiments-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn data(n: usize) -> Vec<funnel_core::Experience> {
    let spec = ChainSpec {
        skills: 4,
        ..ChainSpec::default()
    };
    spec.experiences(n, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3))
}

#[test]
fn csv_round_trips_exactly() {
    let d = data(200);
    let text = to_csv(&d);
    let back = parse_csv(Path::new("x.csv"), &text).unwrap();
    assert_eq!(back, d);
    assert!(back.iter().any(|e| e.terminal == Some(Terminal::Goal)));
}

#[test]
fn csv_errors_name_line_column_and_field() {
    let p = Path::new("log.csv");
    let good = "skill,reward,duration,terminal,z.pose.0,z_next.pose.0\n0,-1,1,,0.0,1.0\n";
    assert_eq!(parse_csv(p, good).unwrap().len(), 1);
    let e = parse_csv(
        p,
        "skill,reward,duration,terminal,z.pose.0,z_next.pose.0\n0,-1,1,,0.0,abc\n",
    )
    .unwrap_err();
    match e {
        LogError::Cell {
            line, column, name, ..
        } => assert_eq!((line, column, name.as_str()), (2, 6, "z_next.pose.0")),
        other => panic!("{other}"),
    }
    let e = parse_csv(
        p,
        "# comment\nskill,reward,duration,terminal,z.pose.0,z_next.pose.0\n\n0,NaN,1,,0,1\n",
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            LogError::Cell {
                line: 4,
                column: 2,
                ..
            }
        ),
        "{e}"
    );
    let e = parse_csv(
        p,
        "skill,reward,duration,terminal,z.pose.0,z_next.pose.0\n0,-1,1,maybe,0,1\n",
    )
    .unwrap_err();
    assert!(e.to_string().contains("terminal"), "{e}");
    let e = parse_csv(p, "skill,reward,duration,terminal,z.pose.1,z_next.pose.1\n").unwrap_err();
    assert!(e.to_string().contains("z.pose.0"), "{e}");
    let e = parse_csv(p, "skill,reward,duration,z.pose.0,z_next.pose.0\n").unwrap_err();
    assert!(e.to_string().contains("terminal"), "{e}");
    let e = parse_csv(
        p,
        "skill,reward,duration,terminal,z.pose.0,z_next.pose.0,z.mode.0\n",
    )
    .unwrap_err();
    assert!(e.to_string().contains("z_next.mode"), "{e}");
    let e = parse_csv(
        p,
        "skill,reward,duration,terminal,z.pose.0,z_next.pose.0\n0,-1,1,,0\n",
    )
    .unwrap_err();
    assert!(matches!(e, LogError::Cell { line: 2, .. }), "{e}");
    let e = parse_csv(
        p,
        "skill,reward,duration,terminal,z.pose.0,z_next.pose.0\n-3,-1,1,,0,1\n",
    )
    .unwrap_err();
    assert!(e.to_string().contains("skill"), "{e}");
    assert!(matches!(parse_csv(p, ""), Err(LogError::Header { .. })));
    assert!(matches!(
        parse_csv(p, "skill,reward,duration,terminal,z.pose.0,z_next.pose.0\n"),
        Err(LogError::Invalid { .. })
    ));
}

#[test]
fn atomic_write_replaces_whole_or_not_at_all() {
    let d = tmp("atomic");
    let f = d.join("model.ron");
    write_atomic(&f, "first").unwrap();
    write_atomic(&f, "second").unwrap();
    assert_eq!(std::fs::read_to_string(&f).unwrap(), "second");
    // A target that cannot be replaced (a non-empty directory) fails and leaves no temp file.
    let blocker = d.join("dir");
    std::fs::create_dir_all(blocker.join("inner")).unwrap();
    assert!(write_atomic(&blocker, "x").is_err());
    let leftovers: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}

/// A trainer config with 2 exploration episodes, `eval` evaluation episodes and a checkpoint
/// every training episode, written as `DIR/tiny.ron`.
fn tiny_config(dir: &Path, eval: usize) -> PathBuf {
    let cfg = dir.join("tiny.ron");
    std::fs::write(
        &cfg,
        format!("(exploration_episodes: 2, evaluation_episodes: {eval}, checkpoint_every: 1)"),
    )
    .unwrap();
    cfg
}

/// `out` of a command that must have succeeded (else its stderr is the failure message).
fn succeeded(out: std::process::Output) -> std::process::Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_experiments"))
}

/// `experiments run` of the Maze with the tiny config, one training episode, two threads.
fn tiny_run(cfg: &Path, runs: &str, out: &Path) -> std::process::Output {
    bin()
        .args(["run", "--task", "maze", "--runs", runs, "--training", "1"])
        .args(["--threads", "2", "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn fit_then_inspect_from_the_command_line() {
    let d = tmp("cli");
    let log_path = d.join("log.csv");
    std::fs::write(&log_path, to_csv(&data(400))).unwrap();
    let model_path = d.join("model.ron");
    let out = bin()
        .args(["fit", "--experiences"])
        .arg(&log_path)
        .arg("--out")
        .arg(&model_path)
        .output()
        .unwrap();
    let out = succeeded(out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("converged"));
    let model = FunnelModel::from_ron(&std::fs::read_to_string(&model_path).unwrap()).unwrap();
    assert_eq!(
        model,
        FunnelModel::fit(&read_experiences(&log_path).unwrap(), &Default::default())
            .unwrap()
            .0
    );

    let out = bin().arg("inspect").arg(&model_path).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(
        text.contains("regions:") && text.contains("funnels:"),
        "{text}"
    );

    let out = bin()
        .arg("inspect")
        .arg(&model_path)
        .arg("--dot")
        .arg("--experiences")
        .arg(&log_path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("digraph funnels"), "{text}");
    assert!(text.contains("-> goal"), "{text}");

    // Bad input: a config with an invalid value names the file and the field; the existing
    // model file is untouched.
    let cfg = d.join("bad.ron");
    std::fs::write(&cfg, "(gamma: 1.5)").unwrap();
    let before = std::fs::read_to_string(&model_path).unwrap();
    let out = bin()
        .args(["fit", "--experiences"])
        .arg(&log_path)
        .arg("--out")
        .arg(&model_path)
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.ron") && err.contains("gamma"), "{err}");
    assert_eq!(std::fs::read_to_string(&model_path).unwrap(), before);

    // A corrupt model file gives its position.
    let broken = d.join("broken.ron");
    std::fs::write(&broken, &before[..before.len() / 3]).unwrap();
    let out = bin().arg("inspect").arg(&broken).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("line"));
}

#[test]
fn calibrate_prints_outcomes_and_the_success_rate() {
    let out = bin()
        .args([
            "calibrate",
            "--task",
            "maze",
            "--episodes",
            "6",
            "--seed",
            "3",
            "--threads",
            "2",
        ])
        .output()
        .unwrap();
    let out = succeeded(out);
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find(|l| l.starts_with("success_rate: "))
        .unwrap();
    let value = &line["success_rate: ".len()..];
    assert_eq!(value.len(), 5, "three decimals: {line}");
    let rate: f64 = value.parse().unwrap();
    assert!((0.0..=1.0).contains(&rate));
    let out = bin()
        .args(["calibrate", "--task", "nonexistent", "--episodes", "1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("unknown task `nonexistent`") && err.contains("maze"),
        "{err}"
    );
}

#[test]
fn run_writes_a_summary_and_refuses_another_experiment_in_the_same_folder() {
    let d = tmp("run");
    let _ = std::fs::remove_dir_all(d.join("out"));
    let cfg = tiny_config(&d, 2);
    let run = |runs: &str| tiny_run(&cfg, runs, &d.join("out"));
    succeeded(run("1"));
    let summary = std::fs::read_to_string(d.join("out/summary.csv")).unwrap();
    assert!(summary.starts_with(
        "task,robot,condition,policy,checkpoint,run,episodes,successes,success_rate,mean_time_s\n"
    ));
    assert_eq!(summary.lines().count(), 1 + 3, "{summary}");
    let out = run("2");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("different experiment"));
    // A bad parameter names the file and the field before anything runs.
    std::fs::write(&cfg, "(funnel: (gamma: 2.0))").unwrap();
    let out = bin()
        .args(["run", "--task", "maze", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(d.join("never"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("tiny.ron") && err.contains("gamma"), "{err}");
    assert!(!d.join("never").exists());
}

#[test]
fn a_task_given_by_path_is_named_by_its_file() {
    let d = tmp("bypath");
    let _ = std::fs::remove_dir_all(d.join("out"));
    let cfg = tiny_config(&d, 1);
    let task = experiments::task::tasks_dir().join("maze.ron");
    let out = bin()
        .args(["run", "--runs", "1", "--training", "1", "--task"])
        .arg(&task)
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(d.join("out"))
        .output()
        .unwrap();
    succeeded(out);
    assert!(
        d.join("out/runs/maze-floating-contact_modes-run0/done")
            .exists()
    );
    let summary = std::fs::read_to_string(d.join("out/summary.csv")).unwrap();
    assert!(
        summary
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("maze,floating,"),
        "{summary}"
    );
}

#[test]
fn sweep_checks_every_set_before_anything_runs_and_writes_a_report() {
    let d = tmp("sweep");
    let _ = std::fs::remove_dir_all(d.join("out"));
    let cfg = tiny_config(&d, 2);
    let sweep = |sets: &[&str], out: &str| {
        let mut c = bin();
        c.args([
            "sweep",
            "--task",
            "maze",
            "--runs",
            "1",
            "--training",
            "1",
            "--both-conditions",
            "--config",
        ])
        .arg(&cfg)
        .arg("--out")
        .arg(d.join(out));
        for s in sets {
            c.args(["--set", s]);
        }
        c.output().unwrap()
    };
    for (set, says) in [
        ("funnel.eps=1", "no field `eps`"),
        ("funnel.eps_s=0", "eps_s"),
        ("funnel.eps_s", "expected PATH=V1"),
        ("seed=1,2", "the grid sets it"),
    ] {
        let out = sweep(&[set], "never");
        assert!(!out.status.success(), "{set}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{set}: {err}");
        assert!(!d.join("never").exists(), "{set}");
    }
    let out = succeeded(sweep(&["funnel.p_gen=0.1,0"], "out"));
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(report.contains("| set1: p_gen=0 |"), "{report}");
    let summary = std::fs::read_to_string(d.join("out/summary.csv")).unwrap();
    assert!(summary.lines().next().unwrap().ends_with(",funnel.p_gen"));
    assert!(d.join("out/report.md").exists());
    assert!(report.contains("contact-mode effect"), "{report}");
    // The figures of a sweep: the contact-mode effect per setting, PNG and SVG.
    let out = succeeded(bin().arg("figures").arg(d.join("out")).output().unwrap());
    let listed = String::from_utf8_lossy(&out.stdout);
    for ext in ["png", "svg"] {
        let f = d.join(format!("out/figures/fig_sweep_maze_floating.{ext}"));
        assert!(listed.contains(&f.display().to_string()), "{listed}");
        assert!(
            std::fs::metadata(&f).unwrap().len() > 3_000,
            "{}",
            f.display()
        );
    }
    assert!(!d.join("out/figures/fig5_maze_floating.png").exists());
}

/// Bad input found by trying the binary as a skeptical user would: each is one clear error
/// (exit 1, no panic, nothing written outside `--out`), never a crash or a silent success.
#[test]
fn bad_inputs_are_clear_errors_not_panics() {
    let d = tmp("bad-inputs");
    let fails = |args: &[&str], says: &str| {
        let out = bin().current_dir(&d).args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    };
    // A header index that would overflow (it used to panic in the log reader).
    let huge = d.join("huge.csv");
    std::fs::write(
        &huge,
        "skill,reward,duration,terminal,z.pose.0,z_next.pose.0,z.pose.18446744073709551615,\
         z_next.pose.18446744073709551615\n0,-1,1,,1,2,3,4\n",
    )
    .unwrap();
    let m = d.join("m.ron").display().to_string();
    fails(
        &[
            "fit",
            "--experiences",
            &huge.display().to_string(),
            "--out",
            &m,
        ],
        "beyond the limit of 256",
    );
    // `inspect --dot` with a log of another layout (it used to panic on an assertion).
    let log = d.join("log.csv");
    std::fs::write(&log, to_csv(&data(200))).unwrap();
    let log = log.display().to_string();
    succeeded(
        bin()
            .args(["fit", "--experiences", &log, "--out", &m])
            .output()
            .unwrap(),
    );
    let other = d.join("other.csv");
    std::fs::write(
        &other,
        "skill,reward,duration,terminal,z.pose.0,z_next.pose.0\n0,-1,1,,1,2\n",
    )
    .unwrap();
    fails(
        &[
            "inspect",
            &m,
            "--dot",
            "--experiences",
            &other.display().to_string(),
        ],
        "experience 0",
    );
    // Task names that would escape --out or name nothing; an empty goal box.
    let maze = std::fs::read_to_string(experiments::task::tasks_dir().join("maze.ron")).unwrap();
    for (name, text, says) in [
        (
            "escape",
            maze.replace("name: \"maze\"", "name: \"../../escape\""),
            "name",
        ),
        (
            "empty",
            maze.replace("name: \"maze\"", "name: \"\""),
            "name",
        ),
        (
            "box",
            maze.replace(
                "(index: 1, min: Some(41.0))",
                "(index: 1, min: Some(41.0), max: Some(1.0))",
            ),
            "the box is empty",
        ),
    ] {
        assert_ne!(text, maze, "{name}: the maze file changed");
        // Checked when the file is parsed, before its MJCF (not beside it here) is loaded.
        let path = d.join(format!("{name}.ron"));
        std::fs::write(&path, text).unwrap();
        let out = d.join(format!("out-{name}")).display().to_string();
        fails(
            &["run", "--task", &path.display().to_string(), "--out", &out],
            says,
        );
    }
    assert!(!d.join("../../escape-floating-contact_modes-run0").exists());
    let out = d.join("out").display().to_string();
    fails(
        &["run", "--task", "maze", "--runs", "0", "--out", &out],
        "--runs 0",
    );
    fails(
        &[
            "run",
            "--task",
            "maze",
            "--threads",
            "100000",
            "--out",
            &out,
        ],
        "at most 256",
    );
    fails(
        &[
            "run", "--task", "maze", "--runs", "1", "--shard", "2/3", "--out", &out,
        ],
        "this shard has no runs",
    );
    fails(
        &["run", "--task", "mazee", "--out", &out],
        "maze, keyhole, drawer",
    );
}

/// Damaged or misdirected results folders and logs get messages that say what to do.
#[test]
fn damaged_folders_and_files_say_what_to_do() {
    let d = tmp("damaged");
    let _ = std::fs::remove_dir_all(d.join("out"));
    let cfg = tiny_config(&d, 1);
    let run = |out: &Path| tiny_run(&cfg, "1", out);
    let err = |o: std::process::Output| {
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    // --out on a regular file.
    let file = d.join("a-file");
    std::fs::write(&file, "x").unwrap();
    assert!(err(run(&file)).contains("names a file, not a folder"));
    // A corrupt state.ron names itself and the fix.
    let out = d.join("out");
    succeeded(run(&out));
    let cell = out.join("runs/maze-floating-contact_modes-run0");
    std::fs::remove_file(cell.join("done")).unwrap();
    std::fs::write(cell.join("state.ron"), "(broken").unwrap();
    let e = err(run(&out));
    assert!(
        e.contains("state.ron") && e.contains("delete the folder"),
        "{e}"
    );
    // A truncated experiment.ron is not "a different experiment".
    let exp = out.join("experiment.ron");
    let text = std::fs::read_to_string(&exp).unwrap();
    std::fs::write(&exp, &text[..text.len() / 2]).unwrap();
    let e = err(run(&out));
    assert!(
        e.contains("unreadable") && !e.contains("different experiment"),
        "{e}"
    );
    // A byte-order mark before the CSV header is not part of the first column's name.
    let log = d.join("bom.csv");
    std::fs::write(&log, format!("\u{feff}{}", to_csv(&data(50)))).unwrap();
    let m = d.join("bom.ron");
    succeeded(
        bin()
            .args(["fit", "--experiences"])
            .arg(&log)
            .arg("--out")
            .arg(&m)
            .output()
            .unwrap(),
    );
}
