//! Measures each open decision on the toy environment: the default configuration against
//! one changed setting at a time, over many seeds, with paired differences.
//!
//! ```text
//! cargo run --release -p recovery --example decisions -- --seeds 20
//! ```
//!
//! Options: `--seeds N` (20), `--exploration N` (50), `--training N` (100), `--eval M` (100),
//! `--every K` (25), `--only PREFIX` (run the conditions whose name starts with it, besides the default), `--verbose` (one line per seed).

use funnel_core::{FunnelParams, QUpdate, SkillGate, error_chain};
use rayon::prelude::*;
use recovery::toy::{ToyEnv, demonstration};
use recovery::{NoObserver, RecoveryError, Trainer, TrainerParams};

struct Args {
    seeds: u64,
    exploration: usize,
    training: usize,
    eval: usize,
    every: usize,
    only: Option<String>,
    verbose: bool,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        seeds: 20,
        exploration: 50,
        training: 100,
        eval: 100,
        every: 25,
        only: None,
        verbose: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        let num = |v: String| v.parse::<usize>().map_err(|e| format!("{flag}: {e}"));
        match flag.as_str() {
            "--seeds" => a.seeds = num(value()?)? as u64,
            "--exploration" => a.exploration = num(value()?)?,
            "--training" => a.training = num(value()?)?,
            "--eval" => a.eval = num(value()?)?,
            "--every" => a.every = num(value()?)?,
            "--only" => a.only = Some(value()?),
            "--verbose" => a.verbose = true,
            other => return Err(format!("unknown option {other}")),
        }
    }
    Ok(a)
}

/// One condition: a name, and how it changes the default parameters.
type Condition = (&'static str, fn(TrainerParams) -> TrainerParams);

fn conditions() -> Vec<Condition> {
    fn funnel(p: TrainerParams, f: impl FnOnce(FunnelParams) -> FunnelParams) -> TrainerParams {
        let fp = f(p.funnel.clone());
        p.funnel(fp)
    }
    // The live choices only: the options measured and not adopted were retired with their
    // measurements in docs/DECISIONS.md (the last commit that runs them: 689973c).
    vec![
        ("default", |p| p),
        ("gate=Literal", |p| {
            funnel(p, |f| f.gate(SkillGate::Literal))
        }),
        ("novelty=off", |p| funnel(p, |f| f.novelty(false))),
        ("q_update=PerSample", |p| {
            funnel(p, |f| f.q_update(QUpdate::PerSample))
        }),
        ("p_gen=0 (no recovery skills)", |p| p.p_gen(0.0)),
        (
            "reuse_radius=None (literal: every proposal a new skill)",
            |p| p.reuse_radius(None),
        ),
        ("temperature=0.2", |p| funnel(p, |f| f.temperature(0.2))),
        ("contact_modes=off", |p| {
            funnel(p, |f| f.use_contact_modes(false))
        }),
        ("greedy_prior_count=0 (paper: greedy on q)", |p| {
            funnel(p, |f| f.greedy_prior_count(0.0))
        }),
        ("greedy_prior_count=3", |p| {
            funnel(p, |f| f.greedy_prior_count(3.0))
        }),
        ("greedy_retry_values=0", |p| {
            funnel(p, |f| f.greedy_retry_values(0))
        }),
        ("greedy_retry_values=2", |p| {
            funnel(p, |f| f.greedy_retry_values(2))
        }),
        (
            "validation_episodes=0 (paper: deploy every new model)",
            |p| p.validation_episodes(0),
        ),
        ("validation_episodes=100", |p| p.validation_episodes(100)),
    ]
}

/// Per seed: demo baseline, initial model (checkpoint 0), final checkpoint; None if the run
/// failed with an error.
#[derive(Clone)]
struct Outcome {
    curve: Vec<f64>,
    demo: f64,
    initial: f64,
    last: f64,
    skills: usize,
}

fn run(params: TrainerParams) -> Result<Outcome, String> {
    let chain = |e: RecoveryError| error_chain(&e);
    let config = params.check().map_err(chain)?;
    let mut trainer = Trainer::new(config, demonstration()).map_err(chain)?;
    trainer
        .run(&ToyEnv::factory, &mut NoObserver)
        .map_err(chain)?;
    let curve = trainer.success_curve();
    Ok(Outcome {
        curve: curve.iter().map(|c| c.1).collect(),
        demo: trainer
            .demonstration_baseline()
            .map_or(f64::NAN, |e| e.success_rate()),
        initial: curve.first().map_or(f64::NAN, |c| c.1),
        last: curve.last().map_or(f64::NAN, |c| c.1),
        skills: trainer.library().recoveries().len(),
    })
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

fn main() {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("decisions: {e}");
            std::process::exit(2);
        }
    };
    let conds: Vec<Condition> = conditions()
        .into_iter()
        .filter(|(n, _)| *n == "default" || args.only.as_deref().is_none_or(|o| n.starts_with(o)))
        .collect();
    println!(
        "toy environment, {} seeds, {} exploration + {} training episodes, {} evaluation \
         episodes per checkpoint (greedy unless stated)\n",
        args.seeds, args.exploration, args.training, args.eval
    );
    let mut default: Vec<Option<Outcome>> = Vec::new();
    for (name, change) in conds {
        let start = std::time::Instant::now();
        let outcomes = run_condition(&args, name, change);
        print_summary(name, &outcomes);
        if name == "default" {
            default = outcomes;
        } else {
            print_paired(&outcomes, &default);
        }
        println!(" [{:.1} s]", start.elapsed().as_secs_f64());
    }
}

/// Every seed's outcome under condition `name` (`None` for a run that failed, said on
/// stderr), each printed with `--verbose`.
fn run_condition(
    args: &Args,
    name: &str,
    change: fn(TrainerParams) -> TrainerParams,
) -> Vec<Option<Outcome>> {
    let base = |seed: u64| {
        TrainerParams::default()
            .seed(seed)
            .exploration_episodes(args.exploration)
            .training_episodes(args.training)
            .evaluation_episodes(args.eval)
            .checkpoint_every(args.every)
    };
    let outcomes: Vec<Option<Outcome>> = (0..args.seeds)
        .into_par_iter()
        .map(|s| {
            run(change(base(s)))
                .map_err(|e| eprintln!("{name}, seed {s}: {e}"))
                .ok()
        })
        .collect();
    if args.verbose {
        for (s, o) in outcomes.iter().enumerate() {
            if let Some(o) = o {
                println!(
                    "  {name} seed {s}: demo {:.2} initial {:.2} final {:.2} skills {}",
                    o.demo, o.initial, o.last, o.skills
                );
            }
        }
    }
    outcomes
}

/// A condition's line (mean ± sd of the demonstration, initial and final success, the
/// skills generated, failed and collapsed runs) and its mean curve, without the newline.
fn print_summary(name: &str, outcomes: &[Option<Outcome>]) {
    let ok: Vec<Outcome> = outcomes.iter().flatten().cloned().collect();
    let errors = outcomes.len() - ok.len();
    let (dm, ds) = mean_sd(&ok.iter().map(|o| o.demo).collect::<Vec<_>>());
    let (im, is) = mean_sd(&ok.iter().map(|o| o.initial).collect::<Vec<_>>());
    let (lm, ls) = mean_sd(&ok.iter().map(|o| o.last).collect::<Vec<_>>());
    let collapsed = ok
        .iter()
        .filter(|o| o.initial < 0.05 || o.last < 0.05)
        .count();
    let (km, _) = mean_sd(&ok.iter().map(|o| o.skills as f64).collect::<Vec<_>>());
    print!(
        "{name:<30} demo {dm:.3} +/- {ds:.3} | initial {im:.3} +/- {is:.3} | final {lm:.3} +/- {ls:.3} | {km:.1} skills generated"
    );
    if errors > 0 {
        print!(" | {errors} runs failed");
    }
    if collapsed > 0 {
        print!(" | {collapsed} runs at 0% at a checkpoint");
    }
    let points = ok.first().map_or(0, |o| o.curve.len());
    let curve: Vec<String> = (0..points)
        .map(|k| {
            let v: Vec<f64> = ok.iter().filter_map(|o| o.curve.get(k).copied()).collect();
            format!("{:.3}", mean_sd(&v).0)
        })
        .collect();
    print!("\n{:<30} mean curve: {}", "", curve.join(" "));
}

/// The paired differences of a condition's initial and final success from the default's,
/// over the seeds where both runs finished, without the newline.
fn print_paired(outcomes: &[Option<Outcome>], default: &[Option<Outcome>]) {
    let diffs: Vec<f64> = outcomes
        .iter()
        .zip(default)
        .filter_map(|(o, d)| Some(o.as_ref()?.last - d.as_ref()?.last))
        .collect();
    let idiffs: Vec<f64> = outcomes
        .iter()
        .zip(default)
        .filter_map(|(o, d)| Some(o.as_ref()?.initial - d.as_ref()?.initial))
        .collect();
    let (qm, qs) = mean_sd(&idiffs);
    let (pm, ps) = mean_sd(&diffs);
    let se = ps / (diffs.len() as f64).sqrt();
    let seq = qs / (idiffs.len() as f64).sqrt();
    print!(
        "\n{:<30} paired vs default (n {}): initial {qm:+.3} +/- {qs:.3} (se {seq:.3}), \
         final {pm:+.3} +/- {ps:.3} (se {se:.3})",
        "",
        diffs.len()
    );
}
