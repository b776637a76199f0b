//! DBSCAN on small crafted sets (expected clusters worked out by hand) and properties.

use funnel_core::dbscan::{BruteForce, Clustering, GridAxis, dbscan, dbscan_points};
use proptest::prelude::*;

fn one_d(points: &[f64], eps: f64, min_samples: usize) -> funnel_core::dbscan::Clustering {
    dbscan(
        &BruteForce::new(points.len(), eps, |i, j| (points[i] - points[j]).abs()),
        min_samples,
    )
}

#[test]
fn two_clusters_and_noise() {
    // {0, 0.5, 1.0} and {10, 10.4, 10.8} are chains with gaps < 1; 5.0 is alone.
    let pts = [0.0, 0.5, 1.0, 5.0, 10.0, 10.4, 10.8];
    let c = one_d(&pts, 0.6, 2);
    assert_eq!(c.n_clusters, 2);
    assert_eq!(c.members(), vec![vec![0, 1, 2], vec![4, 5, 6]]);
    assert_eq!(c.noise(), vec![3]);
}

#[test]
fn strict_radius_and_min_samples_count_the_point_itself() {
    // Distance exactly eps is not a neighbour (the paper's D < eps).
    let pts = [0.0, 1.0];
    assert_eq!(one_d(&pts, 1.0, 2).n_clusters, 0);
    assert_eq!(one_d(&pts, 1.0 + 1e-9, 2).n_clusters, 1);
    // min_samples = 1: every point is a cluster of its own or joins one.
    assert_eq!(one_d(&[0.0, 5.0, 10.0], 1.0, 1).n_clusters, 3);
}

#[test]
fn border_point_joins_but_does_not_expand() {
    // eps 0.6, min_samples 4: 0.2, 0.4 and 0.6 have four neighbours (core); 0.0 has three
    // (0.6 is exactly eps away, not a neighbour) and 1.1 has three (0.6, itself, 1.6): both
    // border points. 1.6 is reachable only through the border point 1.1: noise.
    let pts = [0.0, 0.2, 0.4, 0.6, 1.1, 1.6];
    let c = one_d(&pts, 0.6, 4);
    assert_eq!(c.members(), vec![vec![0, 1, 2, 3, 4]]);
    assert_eq!(c.core, vec![false, true, true, true, false, false]);
    assert_eq!(c.noise(), vec![5]);
}

#[test]
fn empty_input() {
    let c = one_d(&[], 1.0, 3);
    assert_eq!(c.n_clusters, 0);
    assert!(c.labels.is_empty());
}

fn partition_of_cores(c: &funnel_core::dbscan::Clustering, order: &[usize]) -> Vec<Vec<usize>> {
    // Map back to original indices; keep core points only; canonical form.
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); c.n_clusters];
    for (k, &o) in order.iter().enumerate() {
        if c.core[k] {
            groups[c.labels[k].unwrap()].push(o);
        }
    }
    for g in &mut groups {
        g.sort_unstable();
    }
    groups.retain(|g| !g.is_empty());
    groups.sort();
    groups
}

proptest! {
    #[test]
    fn core_partition_is_independent_of_order(
        pts in prop::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 1..60),
        seed in any::<u64>(),
    ) {
        let n = pts.len();
        let mut order: Vec<usize> = (0..n).collect();
        // Deterministic shuffle from the seed.
        let mut s = seed | 1;
        for i in (1..n).rev() {
            s ^= s << 13; s ^= s >> 7; s ^= s << 17;
            order.swap(i, (s % (i as u64 + 1)) as usize);
        }
        let dist = |a: (f64, f64), b: (f64, f64)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
        let id: Vec<usize> = (0..n).collect();
        let c1 = dbscan(&BruteForce::new(n, 1.5, |i, j| dist(pts[i], pts[j])), 3);
        let c2 = dbscan(&BruteForce::new(n, 1.5, |i, j| dist(pts[order[i]], pts[order[j]])), 3);
        prop_assert_eq!(partition_of_cores(&c1, &id), partition_of_cores(&c2, &order));
        // Core status itself does not depend on order.
        for (k, &o) in order.iter().enumerate() {
            prop_assert_eq!(c2.core[k], c1.core[o]);
        }
    }
}

/// Textbook DBSCAN (Ester et al. 1996): full neighbour lists, labels assigned when popped.
fn reference_dbscan(
    n: usize,
    eps: f64,
    min_samples: usize,
    d: impl Fn(usize, usize) -> f64,
) -> Vec<Option<usize>> {
    let nb = |i: usize| {
        (0..n)
            .filter(|&j| j == i || d(i, j) < eps)
            .collect::<Vec<_>>()
    };
    let mut labels = vec![None; n];
    let mut visited = vec![false; n];
    let mut c = 0;
    for p in 0..n {
        if visited[p] {
            continue;
        }
        visited[p] = true;
        let np = nb(p);
        if np.len() < min_samples {
            continue;
        }
        labels[p] = Some(c);
        let mut queue: std::collections::VecDeque<usize> =
            np.into_iter().filter(|&j| j != p).collect();
        while let Some(q) = queue.pop_front() {
            if labels[q].is_none() {
                labels[q] = Some(c);
            }
            if visited[q] {
                continue;
            }
            visited[q] = true;
            let nq = nb(q);
            if nq.len() >= min_samples {
                queue.extend(nq);
            }
        }
        c += 1;
    }
    labels
}

proptest! {
    #[test]
    fn labels_equal_the_textbook_algorithm(
        pts in prop::collection::vec((-8.0f64..8.0, -8.0f64..8.0), 1..120),
        eps in 0.5f64..2.5,
        min_samples in 1usize..6,
    ) {
        let n = pts.len();
        let d = |i: usize, j: usize| ((pts[i].0 - pts[j].0).powi(2) + (pts[i].1 - pts[j].1).powi(2)).sqrt();
        let want = reference_dbscan(n, eps, min_samples, d);
        prop_assert_eq!(&dbscan(&BruteForce::new(n, eps, d), min_samples).labels, &want);
    }
}

/// `D_z` over 5-dimensional rows: `s` = the first three, `o_m` = the last two, weight `w`.
fn d_z(a: &[f64], b: &[f64], w: f64) -> f64 {
    let s: f64 = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
    let m: f64 = (3..5).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
    s + w * m
}

/// The axes `D_z` allows, of which the first `count`.
fn axes_of(w: f64, count: usize) -> Vec<GridAxis> {
    (0..5)
        .map(|coord| GridAxis {
            coord,
            factor: if coord < 3 { 1.0 } else { w },
        })
        .filter(|a| a.factor > 0.0)
        .take(count)
        .collect()
}

fn brute_points(flat: &[f64], eps: f64, min_samples: usize, w: f64) -> Clustering {
    let row = |i: usize| &flat[i * 5..(i + 1) * 5];
    dbscan(
        &BruteForce::new(flat.len() / 5, eps, |i, j| d_z(row(i), row(j), w)),
        min_samples,
    )
}

/// Points around a few centres (so that clusters are dense, touch, and share grid cells),
/// some of them repeated exactly.
fn clustered_points() -> impl Strategy<Value = Vec<f64>> {
    let centre = prop::collection::vec(-3.0f64..3.0, 5);
    let centres = prop::collection::vec(centre, 1..4);
    let offsets = prop::collection::vec(
        (0usize..4, prop::collection::vec(-1.5f64..1.5, 5), 1usize..3),
        1..120,
    );
    (centres, offsets).prop_map(|(centres, offsets)| {
        let mut flat = Vec::new();
        for (c, off, copies) in offsets {
            let c = &centres[c % centres.len()];
            for _ in 0..copies {
                flat.extend(c.iter().zip(&off).map(|(a, b)| a + b));
            }
        }
        flat
    })
}

proptest! {
    #[test]
    fn points_equal_brute_force_on_uniform_points(
        flat in prop::collection::vec(-5.0f64..5.0, 0..600),
        eps in 0.3f64..3.0,
        min_samples in 1usize..7,
        w in prop::sample::select(vec![0.0, 0.5, 1.0, 3.0]),
        count in 0usize..4,
    ) {
        let flat = &flat[..flat.len() / 5 * 5];
        let got = dbscan_points(flat, 5, &axes_of(w, count), eps, min_samples, |a, b| d_z(a, b, w)).unwrap();
        prop_assert_eq!(got, brute_points(flat, eps, min_samples, w));
    }

    #[test]
    fn points_equal_brute_force_on_clustered_points(
        flat in clustered_points(),
        eps in 0.2f64..2.5,
        min_samples in 1usize..9,
        w in prop::sample::select(vec![0.0, 1.0, 3.0]),
        count in 1usize..4,
    ) {
        let got = dbscan_points(&flat, 5, &axes_of(w, count), eps, min_samples, |a, b| d_z(a, b, w)).unwrap();
        prop_assert_eq!(got, brute_points(&flat, eps, min_samples, w));
    }
}

#[test]
fn points_far_from_the_origin_or_not_finite_are_still_exact() {
    // Keys beyond the grid's range drop the axis (brute force along it), never a neighbour;
    // a distance that is NaN or infinite is not below eps.
    let mut flat = Vec::new();
    for (k, x) in [
        1e300,
        1e300,
        -1e300,
        1e12,
        1e12 + 0.5,
        0.0,
        0.3,
        0.6,
        f64::NAN,
        f64::INFINITY,
        0.2,
    ]
    .into_iter()
    .enumerate()
    {
        flat.extend([x, 0.1 * k as f64, 0.0, 1.0, 1.0]);
    }
    for min_samples in 1..4 {
        let got = dbscan_points(&flat, 5, &axes_of(1.0, 3), 1.0, min_samples, |a, b| {
            d_z(a, b, 1.0)
        })
        .unwrap();
        assert_eq!(got, brute_points(&flat, 1.0, min_samples, 1.0));
    }
}

#[test]
fn points_reject_bad_arguments() {
    let flat = [0.0; 10];
    let d = |a: &[f64], b: &[f64]| d_z(a, b, 1.0);
    let ok = axes_of(1.0, 3);
    assert!(dbscan_points(&flat, 0, &ok, 1.0, 3, d).is_err());
    assert!(dbscan_points(&flat, 3, &[], 1.0, 3, d).is_err());
    for eps in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(dbscan_points(&flat, 5, &ok, eps, 3, d).is_err());
    }
    assert!(dbscan_points(&flat, 5, &ok, 1.0, 0, d).is_err());
    let bad = [
        vec![GridAxis {
            coord: 5,
            factor: 1.0,
        }],
        vec![GridAxis {
            coord: 0,
            factor: 0.0,
        }],
        vec![GridAxis {
            coord: 0,
            factor: f64::NAN,
        }],
        axes_of(1.0, 5).into_iter().chain(axes_of(1.0, 1)).collect(),
    ];
    for axes in bad {
        assert!(
            dbscan_points(&flat, 5, &axes, 1.0, 3, d).is_err(),
            "{axes:?}"
        );
    }
    let empty = dbscan_points(&[], 5, &ok, 1.0, 3, d).unwrap();
    assert_eq!((empty.n_clusters, empty.labels.len()), (0, 0));
}
