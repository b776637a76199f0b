//! Fits the bench's synthetic chain (`ChainSpec::default()`, seed = number of experiences,
//! paper parameters) once and prints the wall time of Algorithm 1 and of the whole fit: a
//! fixed amount of work for instruction counts, e.g.
//! `valgrind --tool=callgrind target/release/examples/fit_chain 100000`.

use std::time::Instant;

use funnel_core::algorithm1::algorithm1;
use funnel_core::synthetic::ChainSpec;
use funnel_core::{FunnelModel, FunnelParams, validate_experiences};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = match std::env::args().nth(1) {
        Some(a) => a.parse()?,
        None => 100_000,
    };
    let data = ChainSpec::default().experiences(n, &mut ChaCha8Rng::seed_from_u64(n as u64));
    let cfg = FunnelParams::default().check()?;
    let layout = validate_experiences(&data, None)?;
    let t = Instant::now();
    let a1 = algorithm1(&data, layout, &cfg)?;
    let t_a1 = t.elapsed();
    let t = Instant::now();
    let (model, report) = FunnelModel::fit(&data, &cfg)?;
    let t_fit = t.elapsed();
    println!(
        "{n} experiences: Algorithm 1 {:.1} ms ({} regions), fit {:.1} ms ({} regions, {} \
         funnels, {} + {} sweeps)",
        t_a1.as_secs_f64() * 1e3,
        a1.regions.len(),
        t_fit.as_secs_f64() * 1e3,
        model.regions().len(),
        model.funnels().len(),
        report.q_fit.sweeps,
        report.greedy_fit.map_or(0, |r| r.sweeps)
    );
    Ok(())
}
