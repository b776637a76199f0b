//! The fitted model on the synthetic chain is bit-for-bit what it has always been.
//!
//! Each case fits a model and hashes (FNV-1a, 64 bits) everything it holds: the model's RON
//! text (every region's mean and covariance, every funnel's reward, `q` and `q_greedy`,
//! printed in round-trip precision), the fit report, and Algorithm 1's regions (mean,
//! covariance, log-determinant and member list of each). The expected digests were computed
//! with the code of commit 49f531a, before the clustering, the log-density and the value
//! iteration were made faster, and recomputed once the parameters gained `greedy_prior`
//! (which the RON text holds; with that line removed the new digests equal the old ones);
//! the project's committed experiment results depend on these models staying the same. The
//! cases fit with `greedy_prior: Chain`, the rule of those digests; the default `Returns`
//! has a case of its own.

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
            0x0713_15c5_f16c_fbfe,
            0x0abb_b0d4_a36e_7efa,
            0x8724_1a1e_3e33_5883,
            0x0c2c_f56d_20a4_8f83,
            0xd42c_00be_0fea_8a7a,
            0xc5a0_9478_e3f8_a76d,
            0x5390_4e62_af3a_ec93,
            0xf6e5_1a39_d314_58ef,
            0x7173_3e06_7b57_d487,
            0xda25_e0ee_e9b3_6aa5,
            0x8555_9db4_5cf9_2085,
            0xe0fa_1f3a_683a_b2b9,
            0xb7f3_0f9c_ffa7_02a2,
            0x6570_cb37_cd83_faa5,
            0x4340_2ea0_a040_87f9,
            0x9a2c_b754_f19b_6356,
            0xc3bf_c91f_6237_1521,
            0x7359_e0cc_3e7f_bf4f,
            0x581b_3e50_4d0f_ffe9,
        ],
    );
}

/// The default greedy rule, `Returns`, on the paper's parameters; it changes only the greedy
/// values (`q_greedy`), so its regions and `q` are those of the case "paper".
#[test]
fn the_default_greedy_rule_at_800_experiences() {
    let got = digest(ChainSpec::default(), 800, FunnelParams::default());
    assert_eq!(got, 0x3a57_d437_0e5e_88de, "{got:#018x}");
    let data = ChainSpec::default().experiences(800, &mut ChaCha8Rng::seed_from_u64(800));
    let fit = |p: FunnelParams| FunnelModel::fit(&data, &p.check().unwrap()).unwrap().0;
    let (returns, chain) = (
        fit(FunnelParams::default()),
        fit(FunnelParams::default().greedy_prior(GreedyPrior::Chain)),
    );
    for (a, b) in returns.funnels().iter().zip(chain.funnels()) {
        assert_eq!((a.skill, a.q), (b.skill, b.q));
    }
    assert_eq!(returns.regions().len(), chain.regions().len());
}

/// Ten thousand experiences a case, and the bench's largest size. Slow without
/// optimisation: `cargo test --release -p funnel-core --test fit_digest -- --ignored`.
#[test]
#[ignore]
fn every_case_at_10k_experiences_and_100k() {
    check_all(
        10_000,
        &[
            0x98f6_26be_af4c_0ad3,
            0xa05e_affc_8c4a_c593,
            0x63f0_3c61_dd40_a82e,
            0xdce2_5914_e2b9_fec8,
            0x81b1_b36f_c70a_f50b,
            0x1006_ad91_bdde_08ae,
            0x528b_c821_289f_192d,
            0x053c_a026_be52_95c9,
            0xf1a5_2dcf_eef8_238d,
            0xb1b7_bd9b_3859_ec2c,
            0x3e67_b06c_e48f_9f2c,
            0x0111_bb74_d8b3_e1c2,
            0xdb42_6b89_c0a0_9fc8,
            0xff54_0550_8576_5705,
            0x0bcb_564a_fd51_d678,
            0x4619_2e56_e626_28d3,
            0xf6b1_d15e_9226_0172,
            0xc12c_c83e_be95_57e8,
            0x1bfa_be34_6bb7_c9e0,
        ],
    );
    let p = FunnelParams::default().greedy_prior(GreedyPrior::Chain);
    let got = digest(ChainSpec::default(), 100_000, p);
    assert_eq!(got, 0xd354_aa1e_f9bf_5891, "100k: {got:#018x}");
}
