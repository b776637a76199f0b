//! The Rust side of the Python package's checks: fits a model to an experience log (RON)
//! with the given parameters, answers queries, and times both, so that the pytest suite can
//! compare the numbers with the Python bindings' and `docs/PERFORMANCE.md` can compare the
//! times.
//!
//! ```text
//! reference EXPERIENCES.ron PARAMS.ron QUERIES.csv [REPEAT] [MODEL.ron]
//! ```
//!
//! QUERIES.csv holds one flat state `[pose, object, mode]` per line. Prints one JSON object:
//! the fitted model's RON, per query the greedy skill, the Q-values and a softmax draw
//! seeded by the query's index, the best-of-REPEAT fit time and the mean greedy query time
//! (seconds), and, with MODEL.ron, whether that file loads to the same model.

use std::time::Instant;

use funnel_core::{
    AugmentedState, Experience, FunnelModel, FunnelParams, QueryScratch, StateLayout,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

type Error = Box<dyn std::error::Error>;

fn split(row: &[f64], l: StateLayout) -> AugmentedState {
    AugmentedState::new(
        row[..l.pose].to_vec(),
        row[l.pose..l.pose + l.object].to_vec(),
        row[l.pose + l.object..].to_vec(),
    )
}

fn queries(text: &str, l: StateLayout) -> Result<Vec<AugmentedState>, Error> {
    let mut out = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let row: Result<Vec<f64>, _> = line.split(',').map(|c| c.trim().parse()).collect();
        out.push(split(&row?, l));
    }
    Ok(out)
}

/// Best-of-`repeat` wall time of `f`, seconds, and its last result.
fn timed<T>(repeat: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = f();
    for _ in 0..repeat {
        let t = Instant::now();
        out = f();
        best = best.min(t.elapsed().as_secs_f64());
    }
    (best, out)
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        return Err(
            "usage: reference EXPERIENCES.ron PARAMS.ron QUERIES.csv [REPEAT] [MODEL.ron]".into(),
        );
    }
    let experiences: Vec<Experience> = ron::from_str(&std::fs::read_to_string(&args[1])?)?;
    let params: FunnelParams = ron::from_str(&std::fs::read_to_string(&args[2])?)?;
    let repeat: usize = args.get(4).map_or(Ok(1), |r| r.parse())?;
    let config = params.check()?;
    let (fit_s, fitted) = timed(repeat, || FunnelModel::fit(&experiences, &config));
    let (model, _) = fitted?;
    let zs = queries(&std::fs::read_to_string(&args[3])?, model.layout())?;
    let mut scratch = QueryScratch::default();
    let (greedy_s, _) = timed(repeat, || {
        for z in &zs {
            std::hint::black_box(model.greedy(z, &mut scratch).ok());
        }
    });
    let mut greedy = Vec::new();
    let mut q_values = Vec::new();
    let mut sample = Vec::new();
    for (i, z) in zs.iter().enumerate() {
        greedy.push(model.greedy(z, &mut scratch)?.map(|s| s.0));
        let q: Vec<(u32, f64)> = model
            .q_values(z, &mut scratch)?
            .iter()
            .map(|&(s, v)| (s.0, v))
            .collect();
        q_values.push(q);
        let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
        sample.push(model.sample(z, &mut rng, &mut scratch)?.map(|s| s.0));
    }
    let same_as_file = match args.get(5) {
        Some(path) => Some(FunnelModel::from_ron(&std::fs::read_to_string(path)?)? == model),
        None => None,
    };
    let out = serde_json::json!({
        "model_ron": model.to_ron()?,
        "greedy": greedy,
        "q_values": q_values,
        "sample": sample,
        "fit_seconds": fit_s,
        "greedy_seconds_per_query": greedy_s / zs.len().max(1) as f64,
        "same_as_file": same_as_file,
    });
    println!("{out}");
    Ok(())
}
