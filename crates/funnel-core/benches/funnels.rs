//! DBSCAN, Algorithm 1 and Q fitting at 1k, 10k and 100k experiences (8-dimensional z,
//! 10 skills), on the synthetic chain task. Inputs are built outside the timed closures.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use funnel_core::algorithm1::algorithm1;
use funnel_core::dbscan::dbscan_points;
use funnel_core::features::{FeatureRows, StateDistance};
use funnel_core::synthetic::ChainSpec;
use funnel_core::{FunnelModel, FunnelParams, validate_experiences};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

const SIZES: [usize; 3] = [1_000, 10_000, 100_000];

fn benches(c: &mut Criterion) {
    let spec = ChainSpec::default();
    let cfg = FunnelParams::default().check().unwrap();
    let mut group = c.benchmark_group("funnel-core");
    group.sample_size(10);
    for &n in &SIZES {
        let data = spec.experiences(n, &mut ChaCha8Rng::seed_from_u64(n as u64));
        let layout = validate_experiences(&data, None).unwrap();

        // DBSCAN over the next states of one skill (n / 10 points), as line 5 does.
        let rows = FeatureRows::of_experiences(&data, true, true);
        let points: Vec<f64> = (0..n)
            .filter(|t| t % 10 == 3)
            .flat_map(|t| rows.row(t).iter().copied())
            .collect();
        let dist = StateDistance::new(layout, 1.0);
        let axes = dist.grid_axes(rows.dim());
        group.bench_with_input(BenchmarkId::new("dbscan_one_skill", n), &n, |b, _| {
            b.iter(|| {
                let d = |a: &[f64], b: &[f64]| dist.eval(a, b);
                black_box(dbscan_points(&points, rows.dim(), &axes, 2.0, 3, d).unwrap())
            })
        });
        group.bench_with_input(BenchmarkId::new("algorithm1", n), &n, |b, _| {
            b.iter(|| black_box(algorithm1(&data, layout, &cfg).unwrap()))
        });
        // Whole fit: Algorithm 1, weights, rewards, Q fitting.
        group.bench_with_input(BenchmarkId::new("fit_algorithm1_and_q", n), &n, |b, _| {
            b.iter(|| black_box(FunnelModel::fit(&data, &cfg).unwrap()))
        });
        // Model update after one more episode (regions fixed; weights and Q refit, warm).
        let (model, _) = FunnelModel::fit(&data, &cfg).unwrap();
        let more = {
            let mut v = data.clone();
            v.extend(spec.experiences(10, &mut ChaCha8Rng::seed_from_u64(1)));
            v
        };
        group.bench_with_input(BenchmarkId::new("update_and_q", n), &n, |b, _| {
            b.iter(|| {
                let mut m = model.clone();
                black_box(m.update(&more).unwrap())
            })
        });
    }
    group.finish();
}

criterion_group!(funnel_benches, benches);
criterion_main!(funnel_benches);
