//! The command line and the experience-log format, end to end.

use std::path::{Path, PathBuf};
use std::process::Command;

use experiments::log::{LogError, parse_csv, read_experiences, to_csv, write_atomic, write_new};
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

#[test]
fn concurrent_writers_of_one_file_never_mix_or_fail() {
    // Threads of one process have one process id, like processes on several machines
    // sharing a folder: each writer still gets its own temporary file.
    let d = tmp("concurrent");
    let f = d.join("summary.csv");
    let texts: Vec<String> = (0..8).map(|k| format!("{k}\n").repeat(20_000)).collect();
    std::thread::scope(|s| {
        for t in &texts {
            let f = &f;
            s.spawn(move || {
                for _ in 0..20 {
                    write_atomic(f, t).unwrap();
                }
            });
        }
    });
    assert!(texts.contains(&std::fs::read_to_string(&f).unwrap()));
    // Of several creators of one new file exactly one creates it, and it holds its text.
    let g = d.join("experiment.ron");
    let _ = std::fs::remove_file(&g);
    let created: Vec<bool> = std::thread::scope(|s| {
        let g = &g;
        let handles: Vec<_> = texts
            .iter()
            .map(|t| s.spawn(move || write_new(g, t).unwrap()))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(created.iter().filter(|&&c| c).count(), 1);
    let winner = created.iter().position(|&c| c).unwrap();
    assert_eq!(std::fs::read_to_string(&g).unwrap(), texts[winner]);
    assert!(!write_new(&g, "other").unwrap());
    assert_eq!(std::fs::read_to_string(&g).unwrap(), texts[winner]);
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
        format!(
            "(exploration_episodes: 2, evaluation_episodes: {eval}, checkpoint_every: 1, \
             validation_episodes: 1)"
        ),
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

/// `out` of a command that must have failed with one error line containing each of `says`.
fn failed(out: std::process::Output, says: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "succeeded: {err}");
    for s in says {
        assert!(err.contains(s), "`{s}` not in: {err}");
    }
    said_once(&err);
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

    // One state: its region, and the greedy skill listed first.
    let z = read_experiences(&log_path).unwrap()[0].z.clone();
    let entries: Vec<String> = [&z.pose[..], &z.object, &z.mode]
        .concat()
        .iter()
        .map(f64::to_string)
        .collect();
    let inspect_state = |state: &str| {
        bin()
            .arg("inspect")
            .arg(&model_path)
            .arg("--state")
            .arg(state)
            .output()
            .unwrap()
    };
    let out = succeeded(inspect_state(&entries.join(",")));
    let text = String::from_utf8_lossy(&out.stdout);
    let mut scratch = funnel_core::QueryScratch::default();
    let region = model.current_region(&z, &mut scratch).unwrap();
    let greedy = model.greedy(&z, &mut scratch).unwrap().unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines[0].ends_with(&format!("region R{region}")), "{text}");
    assert!(
        lines[1]
            .trim_start()
            .starts_with(&format!("a{} ", greedy.0)),
        "{text}"
    );
    failed(inspect_state("1,2"), &["--state has 2 entries"]);
    failed(inspect_state("1,x"), &["--state entry 1 `x`"]);

    // Bad input: a config with an invalid value names the file and the field; the existing
    // model file is untouched.
    let cfg = d.join("bad.ron");
    let fit_with_config = |text: &str| {
        std::fs::write(&cfg, text).unwrap();
        bin()
            .args(["fit", "--experiences"])
            .arg(&log_path)
            .arg("--out")
            .arg(&model_path)
            .arg("--config")
            .arg(&cfg)
            .output()
            .unwrap()
    };
    let before = std::fs::read_to_string(&model_path).unwrap();
    failed(fit_with_config("(gamma: 1.5)"), &["bad.ron", "gamma"]);
    assert_eq!(std::fs::read_to_string(&model_path).unwrap(), before);
    // A config that still gives a trainer parameter that moved out of the funnel
    // parameters says where it is now, as `run --config` does.
    for field in recovery::MOVED_FROM_FUNNEL.iter().map(|k| k.name) {
        let out = fit_with_config(&format!("(gamma: 0.9, {field}: 0.2)"));
        let says = ["bad.ron", &format!("`funnel.{field}`"), "at the top level"];
        failed(out, &says);
        assert_eq!(std::fs::read_to_string(&model_path).unwrap(), before);
    }
    // A retired option is refused by name, with the last commit that ran it.
    let out = fit_with_config("(greedy_cap: RealisedReturns)");
    failed(
        out,
        &["bad.ron", "`greedy_cap: RealisedReturns`", "689973c"],
    );
    assert_eq!(std::fs::read_to_string(&model_path).unwrap(), before);

    // A corrupt model file gives its position.
    let broken = d.join("broken.ron");
    std::fs::write(&broken, &before[..before.len() / 3]).unwrap();
    let out = bin().arg("inspect").arg(&broken).output().unwrap();
    failed(out, &["line"]);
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
    failed(out, &["unknown task `nonexistent`", "maze"]);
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
        "task,robot,condition,policy,checkpoint,run,episodes,successes,success_rate,mean_time_s,\
         exploration,training,validation,probes,robot_time_h\n"
    ));
    // demo, mdp and mdp_recovery, the validations of the two checkpoints, and the
    // demonstration with retries (runs/NAME/baselines.csv) on the same evaluation episodes.
    assert_eq!(summary.lines().count(), 1 + 3 + 2 + 1, "{summary}");
    let policy = |p: &str| {
        let rows = summary.lines().skip(1);
        rows.filter(|l| l.split(',').nth(3) == Some(p)).count()
    };
    assert_eq!(policy("validation"), 2, "{summary}");
    assert_eq!(policy("demo_retry"), 1, "{summary}");
    let cell = std::fs::read_dir(d.join("out/runs"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let baselines = std::fs::read_to_string(cell.join("baselines.csv")).unwrap();
    assert!(
        baselines.starts_with("policy,episode,env_seed,success,duration_s,skills\ndemo_retry,0,")
    );
    // A run finished before the baselines existed gets them from the next `run`, unchanged
    // otherwise.
    let state = std::fs::read_to_string(cell.join("state.ron")).unwrap();
    std::fs::remove_file(cell.join("baselines.csv")).unwrap();
    succeeded(run("1"));
    assert_eq!(
        std::fs::read_to_string(cell.join("baselines.csv")).unwrap(),
        baselines
    );
    assert_eq!(
        std::fs::read_to_string(cell.join("state.ron")).unwrap(),
        state
    );
    assert_eq!(
        std::fs::read_to_string(d.join("out/summary.csv")).unwrap(),
        summary
    );
    let out = run("2");
    failed(out, &["different experiment"]);
    // A bad parameter names the file and the field before anything runs; a configuration
    // that still gives `p_gen` inside `funnel` says where it is now.
    let bad: [(&str, &[&str]); 2] = [
        ("(funnel: (gamma: 2.0))", &["tiny.ron", "gamma"]),
        (
            "(funnel: (p_gen: 0))",
            &["tiny.ron", "`funnel.p_gen`", "at the top level"],
        ),
    ];
    for (text, expected) in bad {
        std::fs::write(&cfg, text).unwrap();
        let out = bin()
            .args(["run", "--task", "maze", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(d.join("never"))
            .output()
            .unwrap();
        failed(out, expected);
        assert!(!d.join("never").exists());
    }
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
        ("funnel.p_gen=0", "use --set p_gen=..."),
    ] {
        let out = sweep(&[set], "never");
        assert!(!out.status.success(), "{set}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{set}: {err}");
        assert!(!d.join("never").exists(), "{set}");
    }
    let out = succeeded(sweep(&["p_gen=0.1,0"], "out"));
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(report.contains("| set1: p_gen=0 |"), "{report}");
    let summary = std::fs::read_to_string(d.join("out/summary.csv")).unwrap();
    assert!(summary.lines().next().unwrap().ends_with(",p_gen"));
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

/// Shards of one grid started at once into one folder, as a Slurm array does, then
/// `summarize`: the same summary as one process running the whole grid, and nothing run.
#[test]
fn concurrent_shards_then_summarize_match_one_process() {
    let d = tmp("shards");
    let (one, sharded) = (d.join("one"), d.join("sharded"));
    for f in [&one, &sharded] {
        let _ = std::fs::remove_dir_all(f);
    }
    let cfg = tiny_config(&d, 2);
    let grid = |out: &Path, shard: Option<String>| {
        let mut c = bin();
        c.args(["run", "--task", "maze", "--runs", "2", "--training", "1"])
            .args(["--both-conditions", "--threads", "1", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(out)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped());
        c.args(
            shard
                .map(|s| vec!["--shard".to_string(), s])
                .unwrap_or_default(),
        );
        c
    };
    let shards: Vec<_> = (1..=3)
        .map(|i| grid(&sharded, Some(format!("{i}/3"))).spawn().unwrap())
        .collect();
    succeeded(grid(&one, None).output().unwrap());
    for s in shards {
        succeeded(s.wait_with_output().unwrap());
    }
    let summarize = |dir: &Path| bin().arg("summarize").arg(dir).output().unwrap();
    std::fs::remove_file(sharded.join("summary.csv")).unwrap();
    let out = succeeded(summarize(&sharded));
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.contains("4 of 4 runs finished"), "{said}");
    let read = |p: PathBuf| std::fs::read_to_string(p).unwrap();
    assert_eq!(
        read(sharded.join("summary.csv")),
        read(one.join("summary.csv"))
    );
    succeeded(summarize(&one));
    // The reports differ only in where the time went (wall times).
    let results = |dir: &Path| {
        let r = read(dir.join("report.md"));
        r[..r.find("## Where the time went").unwrap()].to_string()
    };
    assert_eq!(results(&sharded), results(&one));
    // An unfinished run is named, and summarize runs nothing.
    let cell = sharded.join("runs/maze-floating-no_contact_modes-run1");
    std::fs::remove_file(cell.join("done")).unwrap();
    let out = succeeded(summarize(&sharded));
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.contains("3 of 4 runs finished") && said.contains("no_contact_modes-run1"),
        "{said}"
    );
    assert!(!cell.join("done").exists());
    assert_eq!(read(sharded.join("summary.csv")).lines().count(), 1 + 3 * 6);
    // A grid with no finished run, and a folder that is not a results folder.
    for run in std::fs::read_dir(sharded.join("runs")).unwrap() {
        let _ = std::fs::remove_file(run.unwrap().path().join("done"));
    }
    let out = summarize(&sharded);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("none of the 4 runs is finished"), "{err}");
    let out = summarize(&d);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("experiment.ron: not found"), "{err}");
}

/// Bad input found by trying the binary as a skeptical user would: each is one clear error
/// (exit 1, no panic, nothing written outside `--out`), never a crash or a silent success.
/// A command's error output is one line, `error: ` and the cause chain, in which no part is
/// said twice.
fn said_once(stderr: &str) {
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    let line = lines[0].strip_prefix("error: ").expect(stderr);
    let parts: Vec<&str> = line.split(": ").map(str::trim).collect();
    for (i, p) in parts.iter().enumerate() {
        assert!(
            p.len() < 12 || !parts[i + 1..].iter().any(|q| q.contains(p)),
            "`{p}` said twice: {stderr}"
        );
    }
}

#[test]
fn bad_inputs_are_clear_errors_not_panics() {
    let d = tmp("bad-inputs");
    let fails = |args: &[&str], says: &str| {
        let out = bin().current_dir(&d).args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        said_once(&err);
    };
    // Missing and malformed logs: the first line names the file and the problem.
    let missing = d.join("missing.csv").display().to_string();
    let m0 = d.join("m0.ron").display().to_string();
    fails(
        &["fit", "--experiences", &missing, "--out", &m0],
        "missing.csv: No such file",
    );
    let negative = d.join("negative.csv");
    std::fs::write(
        &negative,
        "skill,reward,duration,terminal,z.pose.0,z_next.pose.0\n0,-1,-2,,1,2\n",
    )
    .unwrap();
    let negative = negative.display().to_string();
    fails(
        &["fit", "--experiences", &negative, "--out", &m0],
        "negative.csv: experience 0: `duration` is -2 s",
    );
    // A header index that would overflow: an error, not a panic in the log reader.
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
    // A state far wider than the clustering can use: refused before any fit.
    let wide = d.join("wide.csv");
    let header: String = ["z", "z_next"]
        .iter()
        .flat_map(|p| (0..100).map(move |k| format!(",{p}.pose.{k}")))
        .collect();
    let row: String = (0..200).map(|k| format!(",{k}")).collect();
    std::fs::write(
        &wide,
        format!("skill,reward,duration,terminal{header}\n0,-1,1,{row}\n"),
    )
    .unwrap();
    fails(
        &[
            "fit",
            "--experiences",
            &wide.display().to_string(),
            "--out",
            &m,
        ],
        "wide.csv: the state has 100 pose, 0 object and 0 contact-mode entries, 100 in all; \
         the limit is 64",
    );
    assert!(!d.join("m.ron").exists(), "no model is written");
    // `inspect --dot` with a log of another layout: an error, not a failed assertion.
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
    // `paper` and the Sawyer refuse the same inputs as `run`, before anything runs.
    let file = d.join("a-file");
    std::fs::write(&file, "x").unwrap();
    fails(
        &["paper", "--out", &file.display().to_string()],
        "names a file, not a folder",
    );
    fails(
        &["paper", "--robot", "sawyer", "--runs", "0", "--out", &out],
        "--runs 0",
    );
    fails(
        &["paper", "--threads", "100000", "--out", &out],
        "at most 256",
    );
    fails(
        &[
            "run", "--task", "maze", "--robot", "sawyer", "--runs", "1", "--shard", "2/3", "--out",
            &out,
        ],
        "this shard has no runs",
    );
    fails(
        &[
            "calibrate",
            "--task",
            "maze",
            "--robot",
            "sawyer",
            "--episodes",
            "0",
        ],
        "--episodes 0",
    );
    fails(
        &["calibrate", "--task", "maze", "--threads", "100000"],
        "at most 256",
    );
    // `figures` on a folder that holds no results: said, and no `figures` folder made in it.
    let plain = d.join("plain");
    std::fs::create_dir_all(&plain).unwrap();
    fails(
        &["figures", &plain.display().to_string()],
        "a results folder of `experiments run`",
    );
    assert!(!plain.join("figures").exists());
    // A task file whose Sawyer model is missing, on the Sawyer.
    let no_arm = d.join("no_arm.ron");
    std::fs::write(
        &no_arm,
        maze.replace(
            "sawyer_mjcf: Some(\"maze_sawyer.xml\")",
            "sawyer_mjcf: None",
        ),
    )
    .unwrap();
    fails(
        &[
            "run",
            "--task",
            &no_arm.display().to_string(),
            "--robot",
            "sawyer",
            "--out",
            &d.join("out-arm").display().to_string(),
        ],
        "`sawyer_mjcf`: task `maze` has no model for the sawyer robot",
    );
    // A goal far outside the scene: one warning, and the command goes on.
    let far = d.join("far.ron");
    let mjcf = experiments::task::tasks_dir().join("maze_floating.xml");
    let far_text = maze
        .replace(
            "\"maze_floating.xml\"",
            &format!("{:?}", mjcf.display().to_string()),
        )
        .replacen(
            "(goal_cm: (0.0, 12.3, 0.0))",
            "(goal_cm: (0.0, 12.3, 5000.0))",
            1,
        );
    assert_eq!(far_text.matches("5000.0").count(), 1);
    std::fs::write(&far, far_text).unwrap();
    let out = bin()
        .args([
            "calibrate",
            "--task",
            &far.display().to_string(),
            "--episodes",
            "1",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&succeeded(out).stderr).to_string();
    assert_eq!(err.matches("warning: ").count(), 1, "{err}");
    assert!(
        err.contains("warning: task `maze` (floating): skill 0's goal (0.0, 12.3, 5000.0) cm lies"),
        "{err}"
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

/// The recorded evaluation episodes of a run's checkpoint, as `(episode, skills)` from its
/// episodes.csv (checkpoint column = training episodes done).
fn recorded_evaluations(run: &Path, trained: &str) -> Vec<(String, String)> {
    let text = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[0] == "evaluation" && f[1] == trained)
        .map(|f| (f[2].to_string(), f[8].to_string()))
        .collect()
}

#[test]
fn evaluate_replays_the_recorded_episodes_and_runs_fresh_ones() {
    let d = tmp("evaluate");
    let _ = std::fs::remove_dir_all(d.join("out"));
    let cfg = tiny_config(&d, 3);
    succeeded(tiny_run(&cfg, "1", &d.join("out")));
    let csv = d.join("eval.csv");
    let evaluate = |extra: &[&str]| {
        bin()
            .arg("evaluate")
            .arg(d.join("out"))
            .args(extra)
            .arg("--out")
            .arg(&csv)
            .output()
            .unwrap()
    };
    let out = succeeded(evaluate(&["--checkpoint", "1"]));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("| maze-floating-contact_modes | 1 |"),
        "{table}"
    );
    let rows = |text: &str| -> Vec<(String, String)> {
        text.lines()
            .skip(1)
            .map(|l| l.split(',').collect::<Vec<_>>())
            .map(|f| (f[2].to_string(), f[5].to_string()))
            .collect()
    };
    let run = d.join("out/runs/maze-floating-contact_modes-run0");
    let replayed = rows(&std::fs::read_to_string(&csv).unwrap());
    assert_eq!(replayed, recorded_evaluations(&run, "1"));
    // Fresh episodes 3 and 4, with two retry values, from the run folder itself.
    let out = bin()
        .arg("evaluate")
        .arg(&run)
        .args([
            "--first-episode",
            "3",
            "--episodes",
            "2",
            "--greedy-retry-values",
            "2",
        ])
        .arg("--out")
        .arg(&csv)
        .output()
        .unwrap();
    succeeded(out);
    let fresh = rows(&std::fs::read_to_string(&csv).unwrap());
    assert_eq!(
        fresh.iter().map(|r| r.0.as_str()).collect::<Vec<_>>(),
        ["3", "4"]
    );
    // The paper's greedy rule, with every state written: one row per reset and skill.
    let states = d.join("states.csv");
    let out = bin()
        .arg("evaluate")
        .arg(&run)
        .args(["--paper-greedy", "--states"])
        .arg(&states)
        .arg("--out")
        .arg(&csv)
        .output()
        .unwrap();
    succeeded(out);
    let text = std::fs::read_to_string(&states).unwrap();
    assert!(
        text.starts_with("run,episode,step,skill,pose.0,pose.1,pose.2,"),
        "{text}"
    );
    let skills: usize = rows(&std::fs::read_to_string(&csv).unwrap())
        .iter()
        .map(|r| 1 + r.1.split(' ').filter(|s| !s.is_empty()).count())
        .sum();
    assert_eq!(text.lines().count(), 1 + skills, "{text}");
    // Bad input: a retired option (clap's usage error), too many retry values, a checkpoint
    // the run does not have, not a results folder.
    let out = evaluate(&["--greedy-repeat-limit", "2"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("unexpected argument '--greedy-repeat-limit'"),
        "{err}"
    );
    for (args, says) in [
        (vec!["--greedy-retry-values", "17"], "greedy_retry_values"),
        (
            vec!["--checkpoint", "9"],
            "checkpoint 9 has no recorded evaluation",
        ),
    ] {
        let out = evaluate(&args);
        failed(out, &[says]);
    }
    let out = bin()
        .arg("evaluate")
        .arg(&d)
        .arg("--out")
        .arg(&csv)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("runs"), "{err}");
}

#[test]
fn a_changed_task_under_the_same_name_is_refused_in_a_results_folder() {
    let d = tmp("fingerprint");
    let _ = std::fs::remove_dir_all(d.join("out"));
    let cfg = tiny_config(&d, 1);
    let assets = experiments::task::tasks_dir();
    let text = std::fs::read_to_string(assets.join("maze.ron"))
        .unwrap()
        .replace(
            "floating_mjcf: \"maze_floating.xml\"",
            &format!(
                "floating_mjcf: \"{}\"",
                assets.join("maze_floating.xml").display()
            ),
        );
    let task = d.join("maze.ron");
    let run = |text: &str| {
        std::fs::write(&task, text).unwrap();
        bin()
            .args(["run", "--runs", "1", "--training", "1", "--task"])
            .arg(&task)
            .arg("--config")
            .arg(&cfg)
            .arg("--out")
            .arg(d.join("out"))
            .output()
            .unwrap()
    };
    succeeded(run(&text));
    // The same task again (a comment added) resumes; a changed one is refused.
    succeeded(run(&format!("// the same task\n{text}")));
    let out = run(&text.replace("time_limit_s: 60.0", "time_limit_s: 59.0"));
    failed(out, &["different experiment", "task_fingerprints"]);
    // `evaluate` replays the run only with the task it ran with: the shipped maze differs
    // (its MJCF path is written differently), the run's own file is accepted, and the
    // pessimistic values can be refitted by another rule.
    let evaluate = |extra: &[&str]| {
        bin()
            .arg("evaluate")
            .arg(d.join("out"))
            .args(["--episodes", "1"])
            .args(extra)
            .arg("--out")
            .arg(d.join("eval.csv"))
            .output()
            .unwrap()
    };
    failed(evaluate(&[]), &["another `maze` task", "--task"]);
    std::fs::write(&task, &text).unwrap();
    let own = task.to_str().unwrap();
    succeeded(evaluate(&["--task", own]));
    succeeded(evaluate(&["--task", own, "--greedy-prior-count", "3"]));
    failed(
        evaluate(&["--task", own, "--greedy-prior-count=-1"]),
        &["greedy_prior_count"],
    );
}

/// The binary finds MuJoCo from anywhere (an absolute rpath to the repository's
/// vendor/mujoco), as a binary built in a target folder outside the repository must.
#[test]
fn the_binary_starts_outside_the_repository() {
    let d = tmp("moved");
    let moved = d.join("experiments");
    std::fs::copy(env!("CARGO_BIN_EXE_experiments"), &moved).unwrap();
    let out = Command::new(&moved)
        .arg("--version")
        .env_remove("LD_LIBRARY_PATH")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A run killed at any moment (SIGKILL, so nothing is cleaned up) resumes to the same files as
/// a run that was never interrupted.
#[test]
fn a_killed_run_resumes_to_identical_results() {
    let d = tmp("killed");
    for f in ["whole", "killed"] {
        let _ = std::fs::remove_dir_all(d.join(f));
    }
    let cfg = tiny_config(&d, 2);
    succeeded(tiny_run(&cfg, "1", &d.join("whole")));
    let state = d.join("killed/runs/maze-floating-contact_modes-run0/state.ron");
    let mut child = bin()
        .args(["run", "--task", "maze", "--runs", "1", "--training", "1"])
        .args(["--threads", "2", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(d.join("killed"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once it has saved a few steps (or let it end, if it is faster than the poll).
    let started = std::time::Instant::now();
    while started.elapsed() < std::time::Duration::from_secs(60) {
        let saved =
            std::fs::read_to_string(&state).is_ok_and(|t| t.matches("episode:").count() > 3);
        if saved || child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let _ = child.kill();
    child.wait().unwrap();
    succeeded(tiny_run(&cfg, "1", &d.join("killed")));
    for f in [
        "summary.csv",
        "runs/maze-floating-contact_modes-run0/episodes.csv",
    ] {
        assert_eq!(
            std::fs::read_to_string(d.join("whole").join(f)).unwrap(),
            std::fs::read_to_string(d.join("killed").join(f)).unwrap(),
            "{f}"
        );
    }
}
