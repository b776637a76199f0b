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
//! ones, the 10k and 100k cases included), and again once every model file writes
//! `fail_timeouts` (with that line taken out of the text, the new digests equal the previous
//! ones, all three sizes, also with `fail_timeouts: true`: the synthetic chain has no
//! timeouts); the project's committed experiment results depend on these models
//! staying the same. The cases fit with `greedy_prior: Chain`, the rule of those digests, no
//! retry values (which `Chain` does not use) and `fail_timeouts: false`; the rules from
//! realised returns have cases of their own, with retry values off as their digests were
//! computed and with the default's one retry value.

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
            .fail_timeouts(false)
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
            0x5e29_29e7_7e2b_86bc,
            0x556a_17d6_60f7_54ce,
            0x10d6_686a_873b_e959,
            0x26bc_fe5c_5cc0_d869,
            0xe753_0707_dfe3_6d38,
            0x23e0_f2a6_0433_019b,
            0x790f_aafc_b4e9_63dd,
            0x046f_c58d_d030_7b59,
            0xb7ec_0fa5_95b7_3e0d,
            0xe9f3_4462_38f6_a75f,
            0x9668_a0c6_4273_1f15,
            0x2952_19d8_c361_62db,
            0xb7f3_0f9c_ffa7_02a2,
            0x80b4_f3f5_b58a_8d09,
            0x102c_e240_6ca5_ef3d,
            0x144d_a2c1_ec14_c854,
            0x4db5_0dea_b435_646d,
            0x7960_3f01_3bc4_432b,
            0x6175_2a6b_cee0_312d,
        ],
    );
}

/// The greedy rules from realised returns, `Returns`, the default `GreedyReturns` and
/// `RepeatsFail`, on the paper's parameters, without retry values and (the first two) with
/// the default's one; they change only the greedy values (`q_greedy`, `q_retries`), so their
/// regions and `q` are those of the case "paper".
#[test]
fn the_returns_greedy_rules_at_800_experiences() {
    let off = || {
        FunnelParams::default()
            .greedy_retry_values(0)
            .fail_timeouts(false)
    };
    let rule = |r: GreedyPrior| off().greedy_prior(r);
    let got = digest(ChainSpec::default(), 800, rule(GreedyPrior::Returns));
    assert_eq!(got, 0x61ec_3c5f_e24a_256c, "{got:#018x}");
    let got = digest(ChainSpec::default(), 800, off());
    assert_eq!(got, 0x7b7f_2aa2_e1f3_7f74, "{got:#018x}");
    let got = digest(ChainSpec::default(), 800, rule(GreedyPrior::RepeatsFail));
    assert_eq!(got, 0x2299_7af2_fc40_0c89, "{got:#018x}");
    let returns_1 = rule(GreedyPrior::Returns).greedy_retry_values(1);
    let got = digest(ChainSpec::default(), 800, returns_1);
    assert_eq!(got, 0x66b5_faae_7dc2_9c72, "{got:#018x}");
    let got = digest(ChainSpec::default(), 800, FunnelParams::default());
    assert_eq!(got, 0xf339_aaa6_6efd_1ada, "{got:#018x}");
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
            0x0c9f_6e16_e3b6_6c2d,
            0x8efd_89f2_b838_4687,
            0x1e0c_627b_b377_8988,
            0x1959_7748_4462_04e2,
            0x7117_835f_4eb7_28d9,
            0x7147_c167_8e5b_3f9c,
            0x9164_0a3e_22c8_ac2b,
            0x01e5_a0c6_c036_2e8f,
            0xace9_fdbc_1517_847f,
            0x092e_bbac_b0f9_e5b2,
            0xb8ab_c874_9266_967c,
            0xd97e_f2d6_d95d_eb64,
            0xdb42_6b89_c0a0_9fc8,
            0x37c9_cfb6_01cf_e319,
            0xa745_249f_327f_188c,
            0xf375_b141_3319_d891,
            0x7e98_8f6c_ab85_201e,
            0x5aa5_6cab_e8b9_0f2c,
            0x89a5_926f_31c1_50e4,
        ],
    );
    let p = FunnelParams::default()
        .greedy_prior(GreedyPrior::Chain)
        .greedy_retry_values(0)
        .fail_timeouts(false);
    let got = digest(ChainSpec::default(), 100_000, p);
    assert_eq!(got, 0xfbbd_1b85_eea6_17ef, "100k: {got:#018x}");
}
