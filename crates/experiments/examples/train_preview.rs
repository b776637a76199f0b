//! Preview of the paper's protocol on one task with the floating end-effector, before the
//! `experiments run` command exists: `cargo run --release -p experiments --example
//! train_preview -- TASK SEEDS TRAINING [no-modes]`.

use experiments::task::Task;
use recovery::{NoObserver, TrainerParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("maze", String::as_str);
    let seeds: u64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(3);
    let training: usize = args.get(3).and_then(|a| a.parse().ok()).unwrap_or(40);
    let no_modes = args.iter().any(|a| a == "no-modes");
    let task = Task::named(name)?;
    task.floating_env()?;
    let factory = || task.floating_env().expect("checked above");
    for seed in 0..seeds {
        let mut p = TrainerParams {
            seed,
            training_episodes: training,
            ..TrainerParams::default()
        };
        p.funnel.use_contact_modes = !no_modes;
        let t = std::time::Instant::now();
        let mut trainer = recovery::Trainer::new(p.check()?, task.demonstration())?;
        trainer.run(&factory, &mut NoObserver)?;
        let demo = trainer
            .demonstration_baseline()
            .map_or(f64::NAN, |e| e.success_rate());
        let curve: Vec<String> = trainer
            .success_curve()
            .iter()
            .map(|(k, s)| format!("{k}:{s:.2}"))
            .collect();
        println!(
            "{name} seed {seed}: demo {demo:.2} | {} | skills {} regions {} | {:.0} s",
            curve.join(" "),
            trainer.library().len(),
            trainer.model().map_or(0, |m| m.regions().len()),
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
