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
//! case included), and again once every model file writes `greedy_retry_values` (with the
//! line `greedy_retry_values: 0,` taken out of the text, the new digests equal the previous
//! ones, the 10k and 100k cases included); the project's committed experiment results depend
//! on these models staying the same. The cases fit with `greedy_prior: Chain`, the rule of
//! those digests, and no retry values (which `Chain` does not use); the rules from realised
//! returns have cases of their own, with retry values off as their digests were computed
//! and with the default's one retry value.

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
    let p = || {
        FunnelParams::default()
            .greedy_prior(GreedyPrior::Chain)
            .greedy_retry_values(0)
    };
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
            0x15b4_206c_4dc2_98e0,
            0x0dcc_8d97_7e7a_25d2,
            0x2924_e5c9_0bde_b635,
            0x4dfe_948f_b17f_d3c5,
            0xffa8_5557_2e87_41d4,
            0x9e3c_b941_b1ed_ed0f,
            0x3820_3df1_a13b_43b1,
            0xb2b1_e916_d071_a59d,
            0x1fc1_0951_6bfe_fbd1,
            0x622c_30e4_e2f9_1253,
            0x3abf_f296_ee62_4c69,
            0x5615_dea2_6683_9c77,
            0xb7f3_0f9c_ffa7_02a2,
            0x8aac_7cd2_a6cb_b34d,
            0xeb47_f850_da0e_4559,
            0xd239_af52_d811_8730,
            0x6281_6d0c_9618_1991,
            0x203c_46a4_64e6_e967,
            0x3b10_1559_a56b_6229,
        ],
    );
}

/// The greedy rules from realised returns, `Returns`, the default `GreedyReturns` and
/// `RepeatsFail`, on the paper's parameters, without retry values and (the first two) with
/// the default's one; they change only the greedy values (`q_greedy`, `q_retries`), so their
/// regions and `q` are those of the case "paper".
#[test]
fn the_returns_greedy_rules_at_800_experiences() {
    let off = || FunnelParams::default().greedy_retry_values(0);
    let rule = |r: GreedyPrior| off().greedy_prior(r);
    let got = digest(ChainSpec::default(), 800, rule(GreedyPrior::Returns));
    assert_eq!(got, 0x3e67_ffa2_da04_3458, "{got:#018x}");
    let got = digest(ChainSpec::default(), 800, off());
    assert_eq!(got, 0xa369_2686_301f_8aa0, "{got:#018x}");
    let got = digest(ChainSpec::default(), 800, rule(GreedyPrior::RepeatsFail));
    assert_eq!(got, 0x5f18_5cb1_a700_083d, "{got:#018x}");
    let returns_1 = rule(GreedyPrior::Returns).greedy_retry_values(1);
    let got = digest(ChainSpec::default(), 800, returns_1);
    assert_eq!(got, 0xd591_0dd7_e11e_5bbe, "{got:#018x}");
    let got = digest(ChainSpec::default(), 800, FunnelParams::default());
    assert_eq!(got, 0xb981_c10a_2191_b346, "{got:#018x}");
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
            0x1ec1_2740_d026_87f9,
            0x9ab7_6835_436b_2b1b,
            0xb27f_7b66_f6f0_75ac,
            0xfbde_160e_04f6_c16e,
            0x73e4_e4f3_60db_79e5,
            0xd644_8a7b_5217_f788,
            0xe4d5_4bb5_1e5c_f60f,
            0x558e_790c_a474_4403,
            0xd58c_87ef_a273_005b,
            0xfd81_89c4_8485_577e,
            0x5677_63d4_bf07_b690,
            0xa092_420b_9d00_78d8,
            0xdb42_6b89_c0a0_9fc8,
            0xbe47_ca80_e1d8_d9ed,
            0x648c_9b70_31de_0c18,
            0x2d50_8d58_af9e_b365,
            0x208f_4015_adf4_d1e2,
            0xb757_cce9_5505_d160,
            0x5a54_0dc7_6017_cc20,
        ],
    );
    let p = FunnelParams::default()
        .greedy_prior(GreedyPrior::Chain)
        .greedy_retry_values(0);
    let got = digest(ChainSpec::default(), 100_000, p);
    assert_eq!(got, 0xabeb_7c9a_f8b7_a073, "100k: {got:#018x}");
}
