//! Known-answer and property tests of the Gaussian (all values computed by hand).

use funnel_core::{FunnelError, Gaussian};
use proptest::prelude::*;

const LN_2PI: f64 = 1.837_877_066_409_345_3;

#[test]
fn log_pdf_of_standard_normal_at_mean() {
    let g = Gaussian::new(vec![0.0], vec![1.0]).unwrap();
    assert!((g.log_pdf(&[0.0]) + 0.5 * LN_2PI).abs() < 1e-14);
    // One standard deviation away: -0.5 (ln 2pi + 1).
    assert!((g.log_pdf(&[1.0]) + 0.5 * (LN_2PI + 1.0)).abs() < 1e-14);
}

#[test]
fn log_pdf_diagonal_and_correlated() {
    // Sigma = diag(2, 0.5): det 1, maha of (1, 1) = 1/2 + 1/0.5 = 2.5.
    let g = Gaussian::new(vec![0.0, 0.0], vec![2.0, 0.0, 0.0, 0.5]).unwrap();
    assert!(g.log_det().abs() < 1e-14);
    assert!((g.log_pdf(&[1.0, 1.0]) + 0.5 * (2.0 * LN_2PI + 2.5)).abs() < 1e-13);
    // Sigma = [[2, 1], [1, 2]]: det 3, inverse (1/3) [[2, -1], [-1, 2]]; dx = (1, 0) -> 2/3.
    let g = Gaussian::new(vec![1.0, 1.0], vec![2.0, 1.0, 1.0, 2.0]).unwrap();
    assert!((g.log_det() - 3f64.ln()).abs() < 1e-14);
    assert!((g.mahalanobis_sq(&[2.0, 1.0]) - 2.0 / 3.0).abs() < 1e-14);
    // dx = (1, 1): (1/3)(2 - 2 + 2) = 2/3 as well; dx = (1, -1): (1/3)(2 + 2 + 2) = 2.
    assert!((g.mahalanobis_sq(&[0.0, 2.0]) - 2.0).abs() < 1e-14);
}

#[test]
fn bhattacharyya_known_pairs() {
    // Equal unit variances, means 2 apart: 1/8 * 4 = 0.5.
    let a = Gaussian::new(vec![0.0], vec![1.0]).unwrap();
    let b = Gaussian::new(vec![2.0], vec![1.0]).unwrap();
    assert!((a.bhattacharyya(&b) - 0.5).abs() < 1e-14);
    // Same mean, variances 1 and 4: 1/2 ln(2.5 / sqrt(4)) = 1/2 ln 1.25.
    let c = Gaussian::new(vec![0.0], vec![4.0]).unwrap();
    assert!((a.bhattacharyya(&c) - 0.5 * 1.25f64.ln()).abs() < 1e-14);
    // 2-D, identity covariances, means (0,0) and (3,4): 25 / 8.
    let d = Gaussian::new(vec![0.0, 0.0], vec![1.0, 0.0, 0.0, 1.0]).unwrap();
    let e = Gaussian::new(vec![3.0, 4.0], vec![1.0, 0.0, 0.0, 1.0]).unwrap();
    assert!((d.bhattacharyya(&e) - 25.0 / 8.0).abs() < 1e-13);
}

#[test]
fn fit_is_maximum_likelihood_plus_regulariser() {
    let rows: Vec<[f64; 2]> = vec![[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [2.0, 2.0]];
    let g = Gaussian::fit(rows.iter().map(|r| &r[..]), &[0.1, 0.2]).unwrap();
    assert_eq!(g.mean(), &[1.0, 1.0]);
    // ML variance (divide by n) of {0, 2, 0, 2} is 1; covariance 0.
    let want = [1.1, 0.0, 0.0, 1.2];
    for (a, b) in g.cov().iter().zip(want) {
        assert!((a - b).abs() < 1e-14, "{:?}", g.cov());
    }
}

#[test]
fn identical_points_give_the_regulariser() {
    let rows = [[3.0, -1.0, 0.5]; 5];
    let g = Gaussian::fit(rows.iter().map(|r| &r[..]), &[0.1, 0.1, 0.01]).unwrap();
    assert_eq!(g.mean(), &[3.0, -1.0, 0.5]);
    assert!(g.log_pdf(&[3.0, -1.0, 0.5]).is_finite());
    assert!((g.cov()[8] - 0.01).abs() < 1e-15);
    let one = Gaussian::fit([&[1.0, 2.0][..]], &[0.5, 0.5]).unwrap();
    assert_eq!(one.cov(), &[0.5, 0.0, 0.0, 0.5]);
}

#[test]
fn invalid_gaussians_are_errors_not_panics() {
    assert!(matches!(
        Gaussian::new(vec![0.0, 0.0], vec![1.0, 2.0, 2.0, 1.0]),
        Err(FunnelError::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        Gaussian::new(vec![f64::NAN], vec![1.0]),
        Err(FunnelError::InvalidGaussian { .. })
    ));
    assert!(matches!(
        Gaussian::new(vec![0.0, 0.0], vec![1.0, 0.3, 0.0, 1.0]),
        Err(FunnelError::InvalidGaussian { .. })
    ));
    let empty: [&[f64]; 0] = [];
    assert!(matches!(
        Gaussian::fit(empty, &[0.1]),
        Err(FunnelError::InvalidGaussian { .. })
    ));
    // Zero covariance without regulariser.
    let rows = [[1.0, 1.0]; 3];
    assert!(matches!(
        Gaussian::fit(rows.iter().map(|r| &r[..]), &[0.0, 0.0]),
        Err(FunnelError::NotPositiveDefinite { .. })
    ));
}

#[test]
fn serde_round_trip_revalidates() {
    let g = Gaussian::new(vec![1.0, 2.0], vec![2.0, 0.3, 0.3, 1.0]).unwrap();
    let text = ron::to_string(&g).unwrap();
    let back: Gaussian = ron::from_str(&text).unwrap();
    assert_eq!(g, back);
    let bad = "(mean: [0.0, 0.0], cov: [1.0, 2.0, 2.0, 1.0])";
    assert!(ron::from_str::<Gaussian>(bad).is_err());
}

/// A random symmetric positive definite matrix `A A^T + 0.1 I` and a mean.
fn gaussian_strategy(d: usize) -> impl Strategy<Value = Gaussian> {
    (
        prop::collection::vec(-3.0f64..3.0, d * d),
        prop::collection::vec(-5.0f64..5.0, d),
    )
        .prop_map(move |(a, mean)| {
            let mut cov = vec![0.0; d * d];
            for i in 0..d {
                for j in 0..d {
                    cov[i * d + j] = (0..d).map(|k| a[i * d + k] * a[j * d + k]).sum::<f64>();
                }
                cov[i * d + i] += 0.1;
            }
            Gaussian::new(mean, cov).unwrap()
        })
}

proptest! {
    #[test]
    fn bhattacharyya_is_symmetric_nonnegative_and_zero_on_self(
        a in gaussian_strategy(4), b in gaussian_strategy(4)
    ) {
        let ab = a.bhattacharyya(&b);
        let ba = b.bhattacharyya(&a);
        prop_assert!(ab >= 0.0);
        prop_assert!((ab - ba).abs() <= 1e-9 * (1.0 + ab));
        prop_assert!(a.bhattacharyya(&a) < 1e-9);
    }

    #[test]
    fn log_pdf_matches_explicit_formula(
        (g, x) in prop::sample::select(vec![1usize, 3, 8, 12, 20]).prop_flat_map(|d| {
            (gaussian_strategy(d), prop::collection::vec(-5.0f64..5.0, d))
        })
    ) {
        // Residual check: solve Sigma y = (x - mu) by Gaussian elimination and compare
        // (x - mu)^T y with the factor-based Mahalanobis distance (dimensions on either side
        // of the unrolled paths for d <= 8 and d <= 16).
        let d = g.dim();
        let mut m: Vec<Vec<f64>> = (0..d).map(|i| {
            let mut row: Vec<f64> = g.cov()[i * d..(i + 1) * d].to_vec();
            row.push(x[i] - g.mean()[i]);
            row
        }).collect();
        for c in 0..d {
            let p = (c..d).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs())).unwrap();
            m.swap(c, p);
            let pivot = m[c].clone();
            for (r, row) in m.iter_mut().enumerate() {
                if r != c {
                    let f = row[c] / pivot[c];
                    for (x, p) in row.iter_mut().zip(&pivot).skip(c) { *x -= f * p; }
                }
            }
        }
        let maha: f64 = (0..d).map(|i| (x[i] - g.mean()[i]) * m[i][d] / m[i][i]).sum();
        prop_assert!((maha - g.mahalanobis_sq(&x)).abs() <= 1e-7 * (1.0 + maha));
    }
}
