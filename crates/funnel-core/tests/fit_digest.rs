//! The fitted model on the synthetic chain is bit-for-bit what it has always been.
//!
//! Each case fits a model and hashes (FNV-1a, 64 bits) everything it learned: the model's RON
//! text without its parameters (every region's mean and covariance, every funnel's reward,
//! `q`, `q_greedy` and `q_retries`, printed in round-trip precision), the mean values' fit
//! report, and Algorithm 1's regions (mean, covariance, log-determinant and member list of
//! each). The parameters are left out so that a parameter that is added or retired does not
//! move a digest by its line alone, and the text is taken in the form of model format 2
//! (which left out an empty `q_greedy` and `q_retries`; format 3 writes every field): what
//! the model learned is what the committed experiment results depend on. The expected digests were computed with this file's cases at commit
//! 689973c (the last with the retired options; the cases are written so that they compile
//! there and here), and every one is unchanged by their retirement, the 10k and 100k cases
//! included.

use funnel_core::algorithm1::algorithm1;
use funnel_core::synthetic::ChainSpec;
use funnel_core::{FunnelModel, FunnelParams, QUpdate, SkillGate, validate_experiences};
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
    fnv1a(
        &mut h,
        as_format_2(&without_params(&model.to_ron().unwrap())).as_bytes(),
    );
    let learned = (report.clusters, report.regions, report.novel_regions);
    let sizes = (report.funnels, report.weights, report.q_fit);
    fnv1a(&mut h, format!("{learned:?}{sizes:?}").as_bytes());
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

/// A model file's text as format 2 wrote it: without the lines of an empty `q_greedy` and
/// `q_retries`, and with its version 2.
fn as_format_2(text: &str) -> String {
    let kept = text.lines().filter(|l| {
        let l = l.trim();
        l != "q_greedy: None," && l != "q_retries: [],"
    });
    let mut out = kept.collect::<Vec<_>>().join("\n");
    if text.ends_with('\n') {
        out.push('\n');
    }
    out.replacen("format_version: 3,", "format_version: 2,", 1)
}

/// A model file's text without its `params: FunnelParams(...)` block.
fn without_params(text: &str) -> String {
    let start = text
        .find("    params: FunnelParams(")
        .expect("a params block");
    let end = start + text[start..].find("\n    ),\n").expect("its end") + "\n    ),\n".len();
    format!("{}{}", &text[..start], &text[end..])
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
    // Without retry values, then the default's one, on the paper's parameters and on each
    // variation of them.
    let p = || FunnelParams::default().greedy_retry_values(0);
    vec![
        ("paper", chain, p()),
        ("default", chain, FunnelParams::default()),
        ("no modes", chain, p().use_contact_modes(false)),
        (
            "default, no modes",
            chain,
            FunnelParams::default().use_contact_modes(false),
        ),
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
        ("flat, default", flat, FunnelParams::default()),
        ("flat, w 3", flat, p().mode_distance_weight(3.0).eps_s(1.5)),
        ("wide, w 0", wide, p().mode_distance_weight(0.0).eps_s(1.5)),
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
        (
            "retry values 3, gamma 0.8",
            chain,
            p().greedy_retry_values(3).gamma(0.8),
        ),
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
    check_all(800, &DIGESTS_800);
}

/// The greedy values never change the regions or the mean values `q`: every greedy setting
/// has the regions and `q` of the paper's greedy policy on `q` (count 0).
#[test]
fn greedy_values_leave_the_mean_values_alone() {
    let data = ChainSpec::default().experiences(800, &mut ChaCha8Rng::seed_from_u64(800));
    let fit = |p: FunnelParams| FunnelModel::fit(&data, &p.check().unwrap()).unwrap().0;
    let plain = fit(FunnelParams::default().greedy_prior_count(0.0));
    let settings = [
        FunnelParams::default(),
        FunnelParams::default().greedy_retry_values(0),
        FunnelParams::default().greedy_prior_count(5.0),
    ];
    for model in settings.map(fit) {
        for (a, b) in model.funnels().iter().zip(plain.funnels()) {
            assert_eq!((a.skill, a.q), (b.skill, b.q));
            assert!(a.q_greedy.is_some() && b.q_greedy.is_none());
        }
        assert_eq!(model.regions(), plain.regions());
    }
}

/// Ten thousand experiences a case, and the bench's largest size. Slow without
/// optimisation: `cargo test --release -p funnel-core --test fit_digest -- --ignored`.
#[test]
#[ignore]
fn every_case_at_10k_experiences_and_100k() {
    check_all(10_000, &DIGESTS_10K);
    let got = digest(ChainSpec::default(), 100_000, FunnelParams::default());
    assert_eq!(got, DIGEST_100K, "100k: {got:#018x}");
}

const DIGESTS_800: [u64; 19] = [
    0x9669_1458_27cc_e086,
    0xdf41_1d50_e50c_42c5,
    0x21c2_d014_8864_2f11,
    0x19ee_3535_592a_cde8,
    0x8f9e_39f0_9236_5318,
    0xb62f_05ab_4d3b_e5bc,
    0x65c4_0908_45b1_e3b6,
    0xfe5d_d23d_8fd2_5bf7,
    0x2f6c_d38d_0b4b_ac33,
    0xa0d2_a541_61f7_8777,
    0xb1bf_9a77_f7c7_f33b,
    0x118a_b23a_ad3b_7d17,
    0x542e_2f34_5da1_1eca,
    0xd59c_9ff8_2f6e_23ed,
    0xc383_5fec_4790_8987,
    0x19ad_7f0f_021c_c3f7,
    0x0f6d_788a_8258_a6d5,
    0x56a7_3016_f917_bb4b,
    0x1ba1_bec7_f560_4e42,
];
const DIGESTS_10K: [u64; 19] = [
    0xece9_7156_b275_bdb1,
    0x312d_95d9_5952_e43d,
    0x9af4_11b3_f5ad_d11e,
    0xadbc_c1db_06f4_d6ef,
    0x4404_3deb_412c_0a77,
    0x00b9_3ef9_e640_68d2,
    0x0293_bffb_240f_1f62,
    0xb0f1_7c0f_7c08_80e8,
    0xc9ee_e82a_ccad_4a26,
    0x4662_8afa_2ac7_d298,
    0x35a5_640a_2f4b_c3af,
    0x637f_598a_8169_3382,
    0x901b_5cb1_b483_b80d,
    0x0a45_b4c6_57f6_f286,
    0x6d3d_7461_76fb_3618,
    0xa29f_f164_a220_90d2,
    0x2281_e1d8_c99e_1bcc,
    0x73a8_39e1_daed_de0c,
    0xece9_7156_b275_bdb1,
];
const DIGEST_100K: u64 = 0x7634_309c_27a2_8055;
