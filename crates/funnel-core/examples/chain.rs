//! Learns funnels on a synthetic 10-skill chain task (no simulator) with and without contact
//! modes and prints what was learned. `cargo run --release -p funnel-core --example chain`.

use std::time::Instant;

use funnel_core::synthetic::ChainSpec;
use funnel_core::{FunnelModel, FunnelParams, QueryScratch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let spec = ChainSpec::default();
    let data = spec.experiences(10_000, &mut ChaCha8Rng::seed_from_u64(1));
    println!(
        "synthetic chain: {} skills, {} experiences, 8-dimensional z",
        spec.skills,
        data.len()
    );
    for modes in [true, false] {
        let cfg = FunnelParams::default().use_contact_modes(modes).check()?;
        let t = Instant::now();
        let (model, report) = FunnelModel::fit(&data, &cfg)?;
        let clusters = report.clusters.as_ref().map(|c| c.regions).unwrap_or(0);
        println!(
            "\ncontact modes {}: {} regions ({} from Algorithm 1, {} novel), {} funnels, \
             Q {} in {} sweeps, fit {:.0} ms",
            if modes { "on " } else { "off" },
            report.regions,
            clusters,
            report.novel_regions,
            report.funnels,
            if report.q_fit.converged {
                "converged"
            } else {
                "NOT converged"
            },
            report.q_fit.sweeps,
            t.elapsed().as_secs_f64() * 1e3,
        );
        // Greedy choices at a nominal node and at the blocked error state of the same pose.
        let mut s = QueryScratch::default();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let nominal = ChainSpec {
            noise: 0.0,
            error_rate: 0.0,
            ..spec
        }
        .experiences(10, &mut rng);
        let blocked = ChainSpec {
            noise: 0.0,
            error_rate: 1.0,
            ..spec
        }
        .experiences(10, &mut rng);
        for k in [3usize, 6] {
            let a = model.greedy(&nominal[k].z, &mut s)?;
            let b = model.greedy(&blocked[k].z, &mut s)?;
            println!(
                "  node {k}: greedy skill free {:?}, blocked {:?}",
                a.map(|x| x.0),
                b.map(|x| x.0)
            );
        }
    }
    Ok(())
}
