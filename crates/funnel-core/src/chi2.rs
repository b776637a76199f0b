//! Chi-square quantiles, for the novelty test on squared Mahalanobis distances.

/// `ln Gamma(x)` for `x > 0` (Lanczos approximation, g = 7, 9 terms; relative error ~1e-15).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection formula.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised lower incomplete gamma `P(a, x)`.
fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let ln_pre = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        // Series.
        let mut sum = 1.0 / a;
        let mut term = sum;
        let mut ap = a;
        for _ in 0..1000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() + ln_pre).exp().min(1.0)
    } else {
        // Continued fraction for Q(a, x) (modified Lentz).
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - (ln_pre.exp() * h)).max(0.0)
    }
}

/// Cumulative distribution of the chi-square distribution with `k` degrees of freedom.
pub fn chi2_cdf(x: f64, k: usize) -> f64 {
    gamma_p(k as f64 / 2.0, x / 2.0)
}

/// Quantile `x` with `chi2_cdf(x, k) = p`, for `p` in (0, 1) and `k >= 1`, by bisection
/// (absolute accuracy ~1e-10).
///
/// # Panics
/// If `k` is 0 or `p` is outside (0, 1) (caller bugs).
pub fn chi2_quantile(p: f64, k: usize) -> f64 {
    assert!(k >= 1, "chi2_quantile: k must be >= 1");
    assert!(p > 0.0 && p < 1.0, "chi2_quantile: p must lie in (0, 1)");
    let mut hi = k as f64 + 10.0;
    while chi2_cdf(hi, k) < p {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_cdf(mid, k) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-10 {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_quantiles() {
        // Reference values from standard chi-square tables (e.g. NIST/SEMATECH handbook).
        let cases = [
            (0.999, 1, 10.828),
            (0.999, 2, 13.816),
            (0.999, 5, 20.515),
            (0.999, 8, 26.124),
            (0.95, 3, 7.815),
            (0.5, 2, 1.386),
        ];
        for (p, k, want) in cases {
            let got = chi2_quantile(p, k);
            assert!((got - want).abs() < 2e-3, "p={p} k={k}: {got} vs {want}");
        }
    }

    #[test]
    fn cdf_of_two_dof_is_closed_form() {
        // chi2 with 2 dof is exponential: F(x) = 1 - exp(-x/2).
        for x in [0.1, 1.0, 3.0, 10.0, 40.0] {
            let want = 1.0 - (-x / 2.0f64).exp();
            assert!((chi2_cdf(x, 2) - want).abs() < 1e-12);
        }
    }
}
