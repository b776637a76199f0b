//! Writes the synthetic chain task (`ChainSpec::default()`, the bench's data: seed = number
//! of experiences) as an experience log in the CSV format `experiments fit` reads
//! (docs/YOUR_ROBOT.md), values in round-trip precision.
//!
//! `cargo run --release -p funnel-core --example chain_log -- 100000 chain_100000.csv`

use std::io::Write;

use funnel_core::synthetic::ChainSpec;
use funnel_core::{Experience, Terminal};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn header(e: &Experience) -> String {
    let mut cols = vec!["skill,reward,duration,terminal".to_string()];
    for w in ["z", "z_next"] {
        let l = e.z.layout();
        for (part, n) in [("pose", l.pose), ("object", l.object), ("mode", l.mode)] {
            cols.extend((0..n).map(|k| format!("{w}.{part}.{k}")));
        }
    }
    cols.join(",")
}

fn row(e: &Experience, out: &mut impl Write) -> std::io::Result<()> {
    let terminal = match e.terminal {
        None => "",
        Some(Terminal::Goal) => "goal",
        Some(Terminal::Timeout) => "timeout",
    };
    write!(out, "{},{},{},{terminal}", e.skill.0, e.reward, e.duration)?;
    for z in [&e.z, &e.z_next] {
        for v in z.pose.iter().chain(&z.object).chain(&z.mode) {
            write!(out, ",{v}")?;
        }
    }
    writeln!(out)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [n, path] = args.as_slice() else {
        return Err("usage: chain_log N OUT.csv".into());
    };
    let n: usize = n.parse()?;
    let data = ChainSpec::default().experiences(n, &mut ChaCha8Rng::seed_from_u64(n as u64));
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    if let Some(first) = data.first() {
        writeln!(out, "{}", header(first))?;
    }
    for e in &data {
        row(e, &mut out)?;
    }
    out.flush()?;
    Ok(())
}
