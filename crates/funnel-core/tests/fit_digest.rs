//! The fitted model on the synthetic chain is bit-for-bit what it has always been.
//!
//! Each case fits a model and hashes (FNV-1a, 64 bits) everything it holds: the model's RON
//! text (every region's mean and covariance, every funnel's reward, `q` and `q_greedy`,
//! printed in round-trip precision), the fit report, and Algorithm 1's regions (mean,
//! covariance, log-determinant and member list of each). The expected digests were computed
//! with the code of commit 49f531a, before the clustering, the log-density and the value
//! iteration were made faster, recomputed once the parameters gained `greedy_prior` (which
//! the RON text holds; with that line removed the new digests equal the old ones), and again
//! once the model file became version 2 without `successor_threshold` and `p_gen` (with the
//! version and those two lines put back, the new digests equal the previous ones, the 100k
//! case included); the project's committed experiment results depend on these models staying
//! the same. The cases fit with `greedy_prior: Chain`, the rule of those digests; the
//! default `Returns` has a case of its own.

use funnel_core::algorithm1::algorithm1;
use funnel_core::synthetic::ChainSpec;
use funnel_core::{
    FunnelModel, FunnelParams, GreedyPrior, QUpdate, SkillGate, validate_experiences,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn fnv1a(hash: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *hash ^= u64::from(b);
        *hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
}

/// Digest of the model fitted to `n` experiences of `spec` (seed `n`, as in the bench), or
/// of the error if the fit fails.
fn digest(spec: ChainSpec, n: usize, params: FunnelParams) -> u64 {
    let data = spec.experiences(n, &mut ChaCha8Rng::seed_from_u64(n as u64));
    let cfg = params.check().unwrap();
    let mut h = 0xcbf2_9ce4_8422_2325;
    let (model, report) = match FunnelModel::fit(&data, &cfg) {
        Ok(fitted) => fitted,
        Err(e) => {
            fnv1a(&mut h, e.to_string().as_bytes());
            return h;
        }
    };
    let layout = validate_experiences(&data, None).unwrap();
    let a1 = algorithm1(&data, layout, &cfg).unwrap();
    fnv1a(&mut h, model.to_ron().unwrap().as_bytes());
    fnv1a(&mut h, format!("{report:?}").as_bytes());
    for (g, members) in &a1.regions {
        let (mean, cov, log_det) = (g.mean(), g.cov(), g.log_det());
        fnv1a(
            &mut h,
            format!("{mean:?}{cov:?}{log_det:?}{members:?}").as_bytes(),
        );
    }
    fnv1a(
        &mut h,
        format!("{:?}{:?}", a1.funnels, a1.report).as_bytes(),
    );
    h
}

/// The configurations: (name, task, parameters). Besides the paper's parameters with and
/// without contact modes: DBSCAN's radius and density, the task's shape and the mode
/// weight, the value rules, the gate and the weights.
fn cases() -> Vec<(&'static str, ChainSpec, FunnelParams)> {
    let chain = ChainSpec::default();
    let flat = ChainSpec {
        skills: 4,
        pose_dim: 2,
        object_dim: 0,
        mode_dim: 2,
        error_rate: 0.35,
        noise: 0.8,
    };
    let wide = ChainSpec {
        skills: 6,
        pose_dim: 1,
        object_dim: 2,
        mode_dim: 4,
        error_rate: 0.1,
        noise: 1.5,
    };
    let p = || FunnelParams::default().greedy_prior(GreedyPrior::Chain);
    let gradient = p().q_update(QUpdate::BatchGradient);
    vec![
        ("paper", chain, p()),
        ("no modes", chain, p().use_contact_modes(false)),
        ("eps 0.7", chain, p().eps_s(0.7)),
        (
            "eps 2.5, min_samples 1",
            chain,
            p().eps_s(2.5).min_samples(1),
        ),
        ("min_samples 8", chain, p().min_samples(8)),
        ("eps 4, min_samples 5", chain, p().eps_s(4.0).min_samples(5)),
        ("flat", flat, p()),
        ("wide", wide, p()),
        ("flat, w 3", flat, p().mode_distance_weight(3.0).eps_s(1.5)),
        ("wide, w 0", wide, p().mode_distance_weight(0.0).eps_s(1.5)),
        ("batch average", chain, p().q_update(QUpdate::BatchAverage)),
        (
            "batch gradient",
            chain,
            gradient.clone().alpha(0.002).max_sweeps(500),
        ),
        ("diverging", chain, gradient),
        (
            "per sample",
            chain,
            p().q_update(QUpdate::PerSample).alpha(0.05).max_sweeps(300),
        ),
        ("literal gate", chain, p().gate(SkillGate::Literal)),
        ("greedy prior 0", chain, p().greedy_prior_count(0.0)),
        (
            "greedy prior 5, gamma 0.8",
            chain,
            p().greedy_prior_count(5.0).gamma(0.8),
        ),
        ("no weight floor", chain, p().weight_floor(0.0)),
        ("no novelty", chain, p().novelty(false)),
    ]
}

/// Fits every case to `n` experiences and fails listing each digest that differs from `want`.
fn check_all(n: usize, want: &[u64]) {
    let cases = cases();
    assert_eq!(cases.len(), want.len());
    let wrong: Vec<String> = cases
        .into_iter()
        .zip(want)
        .filter_map(|((name, spec, params), &want)| {
            let got = digest(spec, n, params);
            (got != want).then(|| format!("{name}: {got:#018x}, expected {want:#018x}"))
        })
        .collect();
    assert!(
        wrong.is_empty(),
        "the fitted models changed ({n} experiences): {wrong:#?}"
    );
}

#[test]
fn every_case_at_800_experiences() {
    check_all(
        800,
        &[
            0x7e29_5226_9e6d_c2a0,
            0x009f_9d5b_4f80_5ac6,
            0xb1de_ebfe_e4ed_8181,
            0xacab_0377_c24e_2481,
            0xf010_2bf8_c8aa_0fd0,
            0xd390_c24c_203f_44ef,
            0xf276_c673_685e_1af1,
            0x06ba_c476_e719_b8dd,
            0x7e84_0a39_0447_3a09,
            0x7daf_b231_d6ed_d777,
            0x30a6_975c_b780_070d,
            0x4b1e_1280_72fd_6e83,
            0xb7f3_0f9c_ffa7_02a2,
            0x4365_affd_b903_5441,
            0x60e7_6f31_ed3a_15b5,
            0x3489_eea0_8b77_6c0c,
            0xfd69_80b5_b06e_e589,
            0xdf0c_e415_f1ab_8957,
            0x938f_1ca4_5dc9_8ea5,
        ],
    );
}

/// The greedy rules from realised returns, `Returns`, the default `GreedyReturns` and
/// `RepeatsFail`, on the paper's parameters; they change only the greedy values
/// (`q_greedy`), so their regions and `q` are those of the case "paper".
#[test]
fn the_returns_greedy_rules_at_800_experiences() {
    let rule = |r: GreedyPrior| FunnelParams::default().greedy_prior(r);
    let got = digest(ChainSpec::default(), 800, rule(GreedyPrior::Returns));
    assert_eq!(got, 0x3e43_4171_1f07_4d90, "{got:#018x}");
    let got = digest(ChainSpec::default(), 800, FunnelParams::default());
    assert_eq!(got, 0xc023_b6a8_eeb9_4ff8, "{got:#018x}");
    let got = digest(ChainSpec::default(), 800, rule(GreedyPrior::RepeatsFail));
    assert_eq!(got, 0xedb7_bf8b_6cdf_5461, "{got:#018x}");
    let data = ChainSpec::default().experiences(800, &mut ChaCha8Rng::seed_from_u64(800));
    let fit = |p: FunnelParams| FunnelModel::fit(&data, &p.check().unwrap()).unwrap().0;
    let chain = fit(rule(GreedyPrior::Chain));
    let returns = [GreedyPrior::Returns, GreedyPrior::RepeatsFail];
    for model in returns
        .map(|r| fit(rule(r)))
        .into_iter()
        .chain([fit(FunnelParams::default())])
    {
        for (a, b) in model.funnels().iter().zip(chain.funnels()) {
            assert_eq!((a.skill, a.q), (b.skill, b.q));
        }
        assert_eq!(model.regions().len(), chain.regions().len());
    }
}

/// Ten thousand experiences a case, and the bench's largest size. Slow without
/// optimisation: `cargo test --release -p funnel-core --test fit_digest -- --ignored`.
#[test]
#[ignore]
fn every_case_at_10k_experiences_and_100k() {
    check_all(
        10_000,
        &[
            0x0ef8_791d_7e37_a7b9,
            0xe034_af48_0c86_8f6f,
            0xe9ca_6a69_2d5e_bff0,
            0x87eb_5bb3_d16e_d1ea,
            0xd52d_aefd_5dfc_0e11,
            0xa2d4_a283_61b8_5a68,
            0x25db_24fe_ae99_074f,
            0x8af2_fb23_94c1_6643,
            0xb42a_6ca2_0179_2213,
            0x7cfb_bff5_eaf3_308a,
            0x7ba4_82f6_a338_8314,
            0x091f_f92f_d9cf_be6c,
            0xdb42_6b89_c0a0_9fc8,
            0x50ed_092d_ace4_8e51,
            0xbaa1_ccdd_7f00_45e4,
            0x0de3_8b45_d241_7f29,
            0x1248_6034_64c7_a07a,
            0x6031_3024_f623_1ad0,
            0xdf8d_8ea5_271e_ecdc,
        ],
    );
    let p = FunnelParams::default().greedy_prior(GreedyPrior::Chain);
    let got = digest(ChainSpec::default(), 100_000, p);
    assert_eq!(got, 0xd150_aebc_1cd6_2bb3, "100k: {got:#018x}");
}
