//! The learned model: validation, a chain whose values are known by hand, an end-to-end task
//! with two error modes, serialisation, and bad input.

use funnel_core::{
    AugmentedState, Experience, FunnelError, FunnelModel, FunnelParams, GreedyCap, GreedyPrior,
    GreedyTimeouts, QUpdate, QueryScratch, RegionOrigin, SkillGate, SkillId, Terminal,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn st(pose: [f64; 2], mode: [f64; 2]) -> AugmentedState {
    AugmentedState::new(pose.to_vec(), vec![], mode.to_vec())
}

fn exp(
    z: AugmentedState,
    skill: u32,
    reward: f64,
    zn: AugmentedState,
    terminal: Option<Terminal>,
) -> Experience {
    Experience {
        z,
        skill: SkillId(skill),
        reward,
        z_next: zn,
        duration: 1.0,
        terminal,
    }
}

/// Deterministic jitter of +/- 0.2 cm around a point, `k`-th sample.
fn near(p: [f64; 2], k: usize) -> [f64; 2] {
    let a = (k as f64) * 2.399_963; // golden angle
    let r = 0.2 * ((k % 5) as f64 + 1.0) / 5.0;
    [p[0] + r * a.cos(), p[1] + r * a.sin()]
}

const FREE: [f64; 2] = [1.0, 1.0];

/// A (0,0) --a0, r=-1--> B (10,0) --a1, r=-2--> goal (20,0).
fn chain() -> Vec<Experience> {
    let mut v = Vec::new();
    for k in 0..12 {
        v.push(exp(
            st(near([0.0, 0.0], k), FREE),
            0,
            -1.0,
            st(near([10.0, 0.0], k + 3), FREE),
            None,
        ));
        v.push(exp(
            st(near([10.0, 0.0], k), FREE),
            1,
            -2.0,
            st(near([20.0, 0.0], k), FREE),
            Some(Terminal::Goal),
        ));
    }
    v
}

#[test]
fn q_fitting_reaches_the_hand_computed_fixed_point_of_a_chain() {
    // q(B, a1) = -2 (terminal); q(A, a0) = -1 + 0.95 * -2 = -2.9.
    for rule in [
        QUpdate::BatchAverage,
        QUpdate::BatchGradient,
        QUpdate::PerSample,
    ] {
        for gate in [SkillGate::Region, SkillGate::Literal] {
            let cfg = FunnelParams::default()
                .q_update(rule)
                .gate(gate)
                .alpha(if rule == QUpdate::BatchGradient {
                    0.05
                } else {
                    0.5
                })
                .tolerance(1e-12)
                .check()
                .unwrap();
            let (model, report) = FunnelModel::fit(&chain(), &cfg).unwrap();
            assert!(report.q_fit.converged, "{rule:?} {gate:?}: {report:?}");
            assert_eq!(model.regions().len(), 2, "{rule:?}");
            let mut s = QueryScratch::default();
            let qa = model
                .q_value(&st([0.0, 0.0], FREE), SkillId(0), &mut s)
                .unwrap()
                .unwrap();
            let qb = model
                .q_value(&st([10.0, 0.0], FREE), SkillId(1), &mut s)
                .unwrap()
                .unwrap();
            assert!((qa + 2.9).abs() < 1e-8, "{rule:?} {gate:?}: q_A = {qa}");
            assert!((qb + 2.0).abs() < 1e-8, "{rule:?} {gate:?}: q_B = {qb}");
            let r = model
                .reward(&st([0.0, 0.0], FREE), SkillId(0), &mut s)
                .unwrap()
                .unwrap();
            assert!((r + 1.0).abs() < 1e-12);
        }
    }
}

#[test]
fn timeouts_bootstrap_only_when_asked() {
    // The last experience from B times out instead of reaching the goal.
    let mut v = chain();
    let last = v.len() - 1;
    v[last].terminal = Some(Terminal::Timeout);
    for (boot, expect_changed) in [(false, false), (true, true)] {
        let cfg = FunnelParams::default()
            .fail_timeouts(false)
            .bootstrap_timeouts(boot)
            .tolerance(1e-12)
            .check()
            .unwrap();
        let (model, _) = FunnelModel::fit(&v, &cfg).unwrap();
        let mut s = QueryScratch::default();
        let qb = model
            .q_value(&st([10.0, 0.0], FREE), SkillId(1), &mut s)
            .unwrap()
            .unwrap();
        // Without bootstrap every experience of (B, a1) has target -2.
        assert_eq!(
            (qb + 2.0).abs() > 1e-6,
            expect_changed,
            "bootstrap {boot}: {qb}"
        );
    }
}

#[test]
fn fail_timeouts_end_a_timed_out_experience_at_the_floor_in_the_mean_values() {
    // The last experience from B times out. Floor v = -2 / (1 - 0.95) = -40, so its target is
    // -2 + 0.95 * -40 = -40 and the other 11 of (B, a1) keep -2: q_B = (11 * -2 - 40) / 12 =
    // -31 / 6, q_A = -1 + 0.95 q_B. Bootstrapped (the default), q_B stays near -2.
    let mut v = chain();
    let last = v.len() - 1;
    v[last].terminal = Some(Terminal::Timeout);
    let q_at = |params: FunnelParams| {
        let cfg = params.tolerance(1e-12).check().unwrap();
        let (model, _) = FunnelModel::fit(&v, &cfg).unwrap();
        let mut s = QueryScratch::default();
        let mut q = |p: [f64; 2], k: u32| {
            let q = model.q_value(&st(p, FREE), SkillId(k), &mut s);
            q.unwrap().unwrap()
        };
        (q([0.0, 0.0], 0), q([10.0, 0.0], 1))
    };
    let (qa, qb) = q_at(FunnelParams::default().fail_timeouts(true));
    assert!((qb + 31.0 / 6.0).abs() < 1e-8, "q_B = {qb}");
    assert!((qa - (-1.0 - 0.95 * 31.0 / 6.0)).abs() < 1e-8, "q_A = {qa}");
    let (_, qb_boot) = q_at(FunnelParams::default().fail_timeouts(false));
    assert!(qb_boot > -3.0, "bootstrapped q_B = {qb_boot}");
    let both = FunnelParams::default()
        .fail_timeouts(true)
        .bootstrap_timeouts(false);
    match both.check() {
        Err(FunnelError::InvalidParam { field, .. }) => assert_eq!(field, "fail_timeouts"),
        other => panic!("fail_timeouts without bootstrap_timeouts: {other:?}"),
    }
}

/// Start S --a0--> B (60%), E1 (25%: same pose as B, blocked contact) or E2 (15%: overshoot,
/// 6 cm away, free). From B, a1 reaches the goal; from E1, a1 stays stuck and a2 frees it to B;
/// from E2, a3 returns to B. a2 from B does nothing.
fn two_error_task(seed: u64) -> Vec<Experience> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 0.3).unwrap();
    let mode_noise = Normal::new(0.0, 0.03).unwrap();
    let jit =
        |p: [f64; 2], rng: &mut ChaCha8Rng| [p[0] + noise.sample(rng), p[1] + noise.sample(rng)];
    let m = |m: [f64; 2], rng: &mut ChaCha8Rng| {
        [m[0] + mode_noise.sample(rng), m[1] + mode_noise.sample(rng)]
    };
    let (s, b, e2, g) = ([0.0, 0.0], [10.0, 0.0], [10.0, 6.0], [20.0, 0.0]);
    let blocked = [0.1, 1.0];
    let mut v = Vec::new();
    for _ in 0..60 {
        let u: f64 = rng.random();
        let (p, mode) = if u < 0.6 {
            (b, FREE)
        } else if u < 0.85 {
            (b, blocked)
        } else {
            (e2, FREE)
        };
        let z = st(jit(s, &mut rng), m(FREE, &mut rng));
        let zn = st(jit(p, &mut rng), m(mode, &mut rng));
        v.push(exp(z, 0, -1.0, zn, None));
    }
    for _ in 0..25 {
        // B and E1 share poses: only the contact mode tells them apart.
        let pb = jit(b, &mut rng);
        let z = st(pb, m(FREE, &mut rng));
        v.push(exp(
            z,
            1,
            -1.0,
            st(jit(g, &mut rng), m(FREE, &mut rng)),
            Some(Terminal::Goal),
        ));
        let z = st(pb, m(blocked, &mut rng));
        v.push(exp(z.clone(), 1, -2.0, st(pb, m(blocked, &mut rng)), None));
        v.push(exp(
            z,
            2,
            -1.0,
            st(jit(b, &mut rng), m(FREE, &mut rng)),
            None,
        ));
        let z = st(pb, m(FREE, &mut rng));
        v.push(exp(
            z,
            2,
            -1.0,
            st(jit(b, &mut rng), m(FREE, &mut rng)),
            None,
        ));
    }
    for _ in 0..15 {
        let z = st(jit(e2, &mut rng), m(FREE, &mut rng));
        v.push(exp(
            z,
            3,
            -1.0,
            st(jit(b, &mut rng), m(FREE, &mut rng)),
            None,
        ));
    }
    v
}

#[test]
fn end_to_end_two_error_modes() {
    for seed in 0..5u64 {
        let data = two_error_task(seed);
        let mut s = QueryScratch::default();
        let (b, e1, e2) = (
            st([10.0, 0.0], FREE),
            st([10.0, 0.0], [0.1, 1.0]),
            st([10.0, 6.0], FREE),
        );

        // With contact modes: B and E1 fall into different regions, and the greedy policy picks
        // the skill with the higher true value in each (a1 at B: -1; a2 at E1: -1.95 vs a1's
        // -2 + 0.95 * -1.95; a3 at E2).
        let cfg = FunnelParams::default().check().unwrap();
        let (model, report) = FunnelModel::fit(&data, &cfg).unwrap();
        assert!(report.q_fit.converged);
        let rb = model.current_region(&b, &mut s).unwrap();
        let re1 = model.current_region(&e1, &mut s).unwrap();
        let re2 = model.current_region(&e2, &mut s).unwrap();
        assert!(
            rb != re1 && rb != re2 && re1 != re2,
            "seed {seed}: {rb} {re1} {re2}"
        );
        assert_eq!(
            model.greedy(&b, &mut s).unwrap(),
            Some(SkillId(1)),
            "seed {seed}"
        );
        assert_eq!(
            model.greedy(&e1, &mut s).unwrap(),
            Some(SkillId(2)),
            "seed {seed}"
        );
        assert_eq!(
            model.greedy(&e2, &mut s).unwrap(),
            Some(SkillId(3)),
            "seed {seed}"
        );

        // Without contact modes: E1 is indistinguishable from B (same region), E2 still apart.
        let cfg = FunnelParams::default()
            .use_contact_modes(false)
            .check()
            .unwrap();
        let (model, _) = FunnelModel::fit(&data, &cfg).unwrap();
        let rb = model.current_region(&b, &mut s).unwrap();
        assert_eq!(
            rb,
            model.current_region(&e1, &mut s).unwrap(),
            "seed {seed}"
        );
        assert_ne!(
            rb,
            model.current_region(&e2, &mut s).unwrap(),
            "seed {seed}"
        );
        assert_eq!(
            model.greedy(&b, &mut s).unwrap(),
            model.greedy(&e1, &mut s).unwrap()
        );
    }
}

#[test]
fn target_averaging_keeps_values_within_the_range_of_returns() {
    // Without contact modes B and E1 share poses, so their funnels overlap completely; the
    // target-averaging update is a contraction whatever the overlap, and every value lies
    // between the smallest and largest discounted return (rewards are in [-2, -1]).
    for seed in 0..5u64 {
        let data = two_error_task(seed);
        for modes in [true, false] {
            let cfg = FunnelParams::default()
                .use_contact_modes(modes)
                .check()
                .unwrap();
            assert_eq!(cfg.q_update, QUpdate::TargetAverage);
            let (model, report) = FunnelModel::fit(&data, &cfg).unwrap();
            assert!(
                report.q_fit.converged,
                "seed {seed} modes {modes}: {report:?}"
            );
            for f in model.funnels() {
                assert!(
                    f.q <= -1.0 + 1e-9 && f.q >= -2.0 / (1.0 - 0.95) - 1e-9,
                    "seed {seed}: q {}",
                    f.q
                );
            }
        }
    }
}

#[test]
fn literal_gate_makes_every_skill_selectable_everywhere() {
    let data = two_error_task(1);
    let mut s = QueryScratch::default();
    let start = st([0.0, 0.0], FREE);
    let lit = FunnelParams::default()
        .gate(SkillGate::Literal)
        .check()
        .unwrap();
    let (model, _) = FunnelModel::fit(&data, &lit).unwrap();
    assert_eq!(model.q_values(&start, &mut s).unwrap().len(), 4);
    let gated = FunnelParams::default().check().unwrap();
    let (model, _) = FunnelModel::fit(&data, &gated).unwrap();
    let v: Vec<SkillId> = model
        .q_values(&start, &mut s)
        .unwrap()
        .iter()
        .map(|p| p.0)
        .collect();
    assert_eq!(v, vec![SkillId(0)]);
}

#[test]
fn novelty_gives_an_outlier_input_its_own_region() {
    let mut data = chain();
    let fit = |novelty: bool, data: &[Experience]| {
        let cfg = FunnelParams::default().novelty(novelty).check().unwrap();
        let (mut m, _) = FunnelModel::fit(&chain(), &cfg).unwrap();
        m.update(data).unwrap();
        m
    };
    // A skill executed from (40, 40), far from every region, gets stuck there.
    data.push(exp(
        st([40.0, 40.0], FREE),
        1,
        -5.0,
        st([40.0, 40.0], FREE),
        None,
    ));
    let with = fit(true, &data);
    let without = fit(false, &data);
    assert_eq!(with.regions().len(), 3);
    assert!(matches!(
        with.regions()[2].origin,
        RegionOrigin::Novel { experience: 24 }
    ));
    assert_eq!(without.regions().len(), 2);
    let mut s = QueryScratch::default();
    let far = st([40.0, 40.0], FREE);
    assert_eq!(with.current_region(&far, &mut s).unwrap(), 2);
    // The stuck skill's value lives in the novel region; the chain's values are untouched.
    let q_b = with
        .q_value(&st([10.0, 0.0], FREE), SkillId(1), &mut s)
        .unwrap()
        .unwrap();
    assert!((q_b + 2.0).abs() < 1e-4, "{q_b}");
}

#[test]
fn fitting_is_deterministic_and_ron_round_trips() {
    let data = two_error_task(7);
    let cfg = FunnelParams::default().check().unwrap();
    let (a, _) = FunnelModel::fit(&data, &cfg).unwrap();
    let (b, _) = FunnelModel::fit(&data, &cfg).unwrap();
    let text = a.to_ron().unwrap();
    assert_eq!(text, b.to_ron().unwrap());
    let back = FunnelModel::from_ron(&text).unwrap();
    assert_eq!(back, a);
    assert_eq!(back.to_ron().unwrap(), text);
}

/// A version 1 file (written before `successor_threshold` and `p_gen` left the parameters)
/// reads as the same model as its version 2 form, and is written back as version 2.
#[test]
fn version_1_model_files_are_read() {
    let v1 = include_str!("data/model-v1.ron");
    let old = FunnelModel::from_ron(v1).unwrap();
    let v2: String = v1
        .replacen("format_version: 1", "format_version: 2", 1)
        .lines()
        .filter(|l| !l.contains("successor_threshold: 0.1") && !l.contains("p_gen: 0.1"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(old, FunnelModel::from_ron(&v2).unwrap());
    assert_eq!(old.config().greedy_prior, GreedyPrior::Chain);
    assert_eq!(old.config().greedy_retry_values, 0);
    assert!(!old.config().fail_timeouts);
    let written = old.to_ron().unwrap();
    let lines = "        greedy_retry_values: 0,\n        fail_timeouts: false,\n";
    assert!(written.contains(lines), "{written}");
    assert_eq!(written.replacen(lines, "", 1).trim_end(), v2.trim_end());
}

/// Model files always say their retry values; those of earlier builds left them out when 0
/// (their default): such a file reads with 0, not today's default, and a value that is no
/// count is refused.
#[test]
fn a_model_file_without_retry_values_was_written_with_them_off() {
    let cfg = FunnelParams::default().check().unwrap();
    let (m, _) = FunnelModel::fit(&retried_in_place(), &cfg).unwrap();
    let text = m.to_ron().unwrap();
    assert_eq!(FunnelModel::from_ron(&text).unwrap(), m);
    let line = "greedy_retry_values: 1,";
    assert!(text.contains(line), "{text}");
    let old = FunnelModel::from_ron(&text.replacen(line, "", 1)).unwrap();
    assert_eq!(old.config().greedy_retry_values, 0);
    refused_with_line(
        &text,
        (line, "greedy_retry_values: 0.5,"),
        "`greedy_retry_values`: 0.5",
    );
}

/// The model file `text` with `line.0` replaced by `line.1` is refused as a parse error whose
/// message says `want`.
fn refused_with_line(text: &str, line: (&str, &str), want: &str) {
    match FunnelModel::from_ron(&text.replacen(line.0, line.1, 1)) {
        Err(FunnelError::ModelParse { message, .. }) => {
            assert!(message.contains(want), "{message}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_model_file_without_fail_timeouts_was_written_with_them_off() {
    let fit = |p: FunnelParams| FunnelModel::fit(&chain(), &p.check().unwrap()).unwrap().0;
    let m = fit(FunnelParams::default().fail_timeouts(true));
    let text = m.to_ron().unwrap();
    assert_eq!(FunnelModel::from_ron(&text).unwrap(), m);
    let line = "fail_timeouts: true,";
    assert!(text.contains(line), "{text}");
    let old = FunnelModel::from_ron(&text.replacen(line, "", 1)).unwrap();
    assert!(!old.config().fail_timeouts);
    let off = fit(FunnelParams::default().fail_timeouts(false));
    let off_text = off.to_ron().unwrap();
    assert!(off_text.contains("fail_timeouts: false,"), "{off_text}");
    assert_eq!(FunnelModel::from_ron(&off_text).unwrap(), off);
    refused_with_line(
        &text,
        (line, "fail_timeouts: 0,"),
        "`fail_timeouts`: 0 is not",
    );
}

#[test]
fn malformed_model_files_are_rejected_with_position() {
    let data = chain();
    let (m, _) = FunnelModel::fit(&data, &FunnelParams::default().check().unwrap()).unwrap();
    let text = m.to_ron().unwrap();
    let truncated = &text[..text.len() / 2];
    match FunnelModel::from_ron(truncated) {
        Err(FunnelError::ModelParse { line, .. }) => assert!(line > 1),
        other => panic!("{other:?}"),
    }
    let wrong_version = text.replacen("format_version: 2", "format_version: 99", 1);
    let refused = FunnelModel::from_ron(&wrong_version).unwrap_err();
    assert_eq!(
        refused,
        FunnelError::UnsupportedVersion {
            found: 99,
            expected: 2
        }
    );
    assert!(refused.to_string().contains("read it with that build"));
    let stray = text.replacen("temperature: 1.0,", "temperature: 1.0, p_gen: 0.1,", 1);
    assert!(matches!(
        FunnelModel::from_ron(&stray),
        Err(FunnelError::InvalidModel { .. })
    ));
    let bad_gamma = text.replacen("gamma: 0.95", "gamma: 1.5", 1);
    assert!(matches!(
        FunnelModel::from_ron(&bad_gamma),
        Err(FunnelError::InvalidParam { field: "gamma", .. })
    ));
    let bad_region = text.replacen("region: 1,", "region: 7,", 1);
    assert!(matches!(
        FunnelModel::from_ron(&bad_region),
        Err(FunnelError::InvalidModel { .. })
    ));
    let bad_cov = text.replacen("cov: [", "cov: [-", 1);
    assert!(FunnelModel::from_ron(&bad_cov).is_err());
}

#[test]
fn bad_experiences_name_the_index_and_leave_the_model_unchanged() {
    let cfg = FunnelParams::default().check().unwrap();
    assert_eq!(
        FunnelModel::fit(&[], &cfg).unwrap_err(),
        FunnelError::EmptyExperiences
    );
    let mut data = chain();
    data[5].z_next.mode[1] = f64::NAN;
    assert_eq!(
        FunnelModel::fit(&data, &cfg).unwrap_err(),
        FunnelError::NonFiniteExperience {
            index: 5,
            field: "z_next.mode"
        }
    );
    let mut data = chain();
    data[3].reward = f64::INFINITY;
    assert_eq!(
        FunnelModel::fit(&data, &cfg).unwrap_err(),
        FunnelError::NonFiniteExperience {
            index: 3,
            field: "reward"
        }
    );
    let mut data = chain();
    data[2].duration = -1.5;
    let err = FunnelModel::fit(&data, &cfg).unwrap_err();
    assert_eq!(
        err,
        FunnelError::NegativeDuration {
            index: 2,
            duration: -1.5
        }
    );
    assert!(!err.to_string().contains("not finite"), "{err}");
    let mut data = chain();
    for e in &mut data {
        e.z.object = vec![0.0; 70];
        e.z_next.object = vec![0.0; 70];
    }
    let err = FunnelModel::fit(&data, &cfg).unwrap_err();
    assert!(
        matches!(
            err,
            FunnelError::StateTooLarge {
                object: 70,
                limit: 64,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("74 in all"), "{err}");
    let mut data = chain();
    data[4].z.pose.push(1.0);
    assert_eq!(
        FunnelModel::fit(&data, &cfg).unwrap_err(),
        FunnelError::DimensionMismatch {
            index: 4,
            field: "z.pose",
            expected: 2,
            found: 3
        }
    );
    let (mut model, _) = FunnelModel::fit(&chain(), &cfg).unwrap();
    let before = model.clone();
    let mut more = chain();
    more.push(exp(
        st([0.0, f64::NAN], FREE),
        0,
        -1.0,
        st([1.0, 1.0], FREE),
        None,
    ));
    assert!(matches!(
        model.update(&more),
        Err(FunnelError::NonFiniteExperience {
            index: 24,
            field: "z.pose"
        })
    ));
    assert_eq!(model, before);
    let mut s = QueryScratch::default();
    assert_eq!(
        model.greedy(&st([f64::NAN, 0.0], FREE), &mut s),
        Err(FunnelError::NonFiniteState { field: "pose" })
    );
    // A state of another layout (a model of another task) is an error, not a panic.
    let wide = AugmentedState::new(vec![0.0; 3], vec![], FREE.to_vec());
    let err = model.greedy(&wide, &mut s).unwrap_err();
    assert!(
        matches!(err, FunnelError::StateLayoutMismatch { found, expected }
            if found.pose == 3 && expected.pose == 2),
        "{err}"
    );
}

#[test]
fn all_noise_without_novelty_is_an_error() {
    // Three experiences far apart with min_samples 3: every point is noise.
    let v = vec![
        exp(st([0.0, 0.0], FREE), 0, -1.0, st([50.0, 0.0], FREE), None),
        exp(
            st([100.0, 0.0], FREE),
            0,
            -1.0,
            st([150.0, 0.0], FREE),
            None,
        ),
        exp(
            st([200.0, 0.0], FREE),
            0,
            -1.0,
            st([250.0, 0.0], FREE),
            None,
        ),
    ];
    let cfg = FunnelParams::default().novelty(false).check().unwrap();
    assert!(matches!(
        FunnelModel::fit(&v, &cfg),
        Err(FunnelError::InvalidModel { .. })
    ));
    // With novelty each start becomes a region of its own; values stay finite.
    let cfg = FunnelParams::default().check().unwrap();
    let (m, _) = FunnelModel::fit(&v, &cfg).unwrap();
    assert_eq!(m.regions().len(), 3);
    assert!(m.funnels().iter().all(|f| f.q.is_finite()));
}

#[test]
fn softmax_sampling_follows_the_values() {
    let data = two_error_task(3);
    let cfg = FunnelParams::default()
        .gate(SkillGate::Literal)
        .temperature(1.0)
        .check()
        .unwrap();
    let (model, _) = FunnelModel::fit(&data, &cfg).unwrap();
    let mut s = QueryScratch::default();
    let z = st([10.0, 0.0], [0.1, 1.0]);
    let values: Vec<(SkillId, f64)> = model.q_values(&z, &mut s).unwrap().to_vec();
    let max = values.iter().map(|v| v.1).fold(f64::NEG_INFINITY, f64::max);
    let total: f64 = values.iter().map(|v| (v.1 - max).exp()).sum();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let n = 20_000;
    let mut counts = vec![0usize; values.len()];
    for _ in 0..n {
        let a = model.sample(&z, &mut rng, &mut s).unwrap().unwrap();
        counts[values.iter().position(|v| v.0 == a).unwrap()] += 1;
    }
    for (k, (_, v)) in values.iter().enumerate() {
        let p = (v - max).exp() / total;
        let freq = counts[k] as f64 / n as f64;
        // 5 standard errors of a binomial proportion.
        let se = (p * (1.0 - p) / n as f64).sqrt();
        assert!(
            (freq - p).abs() < 5.0 * se + 1e-3,
            "skill {k}: {freq} vs {p}"
        );
    }
}

/// Skill 0 reaches the goal from A at reward -3 in every one of its 20 experiences; skill 1
/// did so at -1 in the `lucky` experiences it has. Both have a funnel in A.
fn reliable_and_lucky(lucky: usize) -> Vec<Experience> {
    let mut v = Vec::new();
    for k in 0..20 {
        let goal = st(near([20.0, 0.0], k), FREE);
        v.push(exp(
            st(near([0.0, 0.0], k), FREE),
            0,
            -3.0,
            goal,
            Some(Terminal::Goal),
        ));
    }
    for k in 0..lucky {
        let goal = st(near([20.0, 0.0], k), FREE);
        v.push(exp(
            st(near([0.0, 0.0], k + 7), FREE),
            1,
            -1.0,
            goal,
            Some(Terminal::Goal),
        ));
    }
    v
}

#[test]
fn greedy_values_do_not_follow_a_few_lucky_samples() {
    let z = st([0.0, 0.0], FREE);
    let greedy = |count: f64, lucky: usize| {
        let cfg = FunnelParams::default()
            .greedy_prior_count(count)
            .check()
            .unwrap();
        let (m, _) = FunnelModel::fit(&reliable_and_lucky(lucky), &cfg).unwrap();
        let mut scratch = QueryScratch::default();
        let values = m.q_values(&z, &mut scratch).unwrap().to_vec();
        assert_eq!(values.len(), 2, "both skills selectable in A: {values:?}");
        (m.greedy(&z, &mut scratch).unwrap(), values)
    };
    // The paper's greedy policy ranks the mean values: two lucky samples win.
    let (pick, values) = greedy(0.0, 2);
    assert_eq!(pick, Some(SkillId(1)), "{values:?}");
    // One pessimistic pseudo-experience (value -3 / (1 - gamma) = -60) outweighs two samples
    // but not twenty: (2 * -1 - 60) / 3 = -20.7 against (20 * -3 - 60) / 21 = -5.7.
    let (pick, values) = greedy(1.0, 2);
    assert_eq!(pick, Some(SkillId(0)));
    // The mean values, which the softmax and the heuristic use, are unchanged.
    assert_eq!(values, greedy(0.0, 2).1);
    // With as much evidence as the other skill, the better skill wins again.
    assert_eq!(greedy(1.0, 20).0, Some(SkillId(1)));
    // A model fitted with the prior, stripped of it, is the model fitted without it.
    let fit = |count: f64| {
        let cfg = FunnelParams::default()
            .greedy_prior_count(count)
            .check()
            .unwrap();
        FunnelModel::fit(&reliable_and_lucky(2), &cfg).unwrap().0
    };
    let stripped = fit(1.0).without_greedy_prior();
    assert_eq!(stripped.to_ron().unwrap(), fit(0.0).to_ron().unwrap());
    let mut scratch = QueryScratch::default();
    assert_eq!(stripped.greedy(&z, &mut scratch).unwrap(), Some(SkillId(1)));
}

/// A (0,0): skill 0 (20 samples, -1) to B (10,0), where skill 2 (3 samples, -1) reaches
/// the goal; or skill 1 (20 samples, -3.5) straight to the goal.
fn thin_successor() -> Vec<Experience> {
    let goal = |k| st(near([20.0, 0.0], k), FREE);
    let mut v = Vec::new();
    for k in 0..20 {
        let (a, b) = (
            st(near([0.0, 0.0], k), FREE),
            st(near([10.0, 0.0], k), FREE),
        );
        v.push(exp(a.clone(), 0, -1.0, b, None));
        v.push(exp(a, 1, -3.5, goal(k), Some(Terminal::Goal)));
    }
    for k in 0..3 {
        let b = st(near([10.0, 0.0], k), FREE);
        v.push(exp(b, 2, -1.0, goal(k), Some(Terminal::Goal)));
    }
    v
}

#[test]
fn the_once_prior_does_not_charge_a_skill_for_its_successors_few_samples() {
    let z = st([0.0, 0.0], FREE);
    let pick = |rule: GreedyPrior| {
        let cfg = FunnelParams::default().greedy_prior(rule).check().unwrap();
        let (m, _) = FunnelModel::fit(&thin_successor(), &cfg).unwrap();
        m.greedy(&z, &mut QueryScratch::default()).unwrap()
    };
    // Floor -3.5 / 0.05 = -70. Chain: q(B, 2) = (3 * -1 - 70) / 4 = -18.25, so
    // q(A, 0) = (20 * (-1 + 0.95 * -18.25) - 70) / 21 = -20.8 < q(A, 1) = -6.67.
    assert_eq!(pick(GreedyPrior::Chain), Some(SkillId(1)));
    // Once: q(A, 0) = (20 * -1.95 - 70) / 21 = -5.19 > -6.67.
    assert_eq!(pick(GreedyPrior::Once), Some(SkillId(0)));
    // Refitting a model's greedy values gives the model fitted with them.
    let fit = |rule: GreedyPrior| {
        let cfg = FunnelParams::default().greedy_prior(rule).check().unwrap();
        FunnelModel::fit(&thin_successor(), &cfg).unwrap().0
    };
    let log = thin_successor();
    let refit = fit(GreedyPrior::Chain)
        .with_greedy_prior(1.0, GreedyPrior::Once, &log)
        .unwrap();
    let once = fit(GreedyPrior::Once);
    for (a, b) in refit.funnels().iter().zip(once.funnels()) {
        let (qa, qb) = (a.q_greedy.unwrap(), b.q_greedy.unwrap());
        assert!((qa - qb).abs() < 1e-4, "{qa} vs {qb}");
    }
    // A log shorter than what the model has seen is refused.
    let err = once
        .with_greedy_prior(1.0, GreedyPrior::Chain, &log[..3])
        .unwrap_err();
    assert!(err.to_string().contains("has seen 43 experiences"), "{err}");
}

/// Two ways from A (0, 0) to B (10, 0), where skill 1 ends at the goal half of the time. The
/// robot cannot tell the two arrivals apart, but they differ: by skill 0 (r -1) skill 1 then
/// always reaches the goal; by the cheaper skill 2 (r -0.5) it always ends in C (0, 20), where
/// skill 3 runs out the time. Twelve episodes each way.
fn aliased_successor() -> Vec<Experience> {
    let (a, b, c, g) = ([0.0, 0.0], [10.0, 0.0], [0.0, 20.0], [20.0, 0.0]);
    let mut v = Vec::new();
    for k in 0..12 {
        let (za, zb) = (st(near(a, k), FREE), st(near(b, k), FREE));
        v.push(exp(za, 0, -1.0, zb.clone(), None));
        v.push(exp(zb, 1, -1.0, st(near(g, k), FREE), Some(Terminal::Goal)));
        let (za, zb, zc) = (
            st(near(a, k + 12), FREE),
            st(near(b, k + 12), FREE),
            st(near(c, k), FREE),
        );
        v.push(exp(za, 2, -0.5, zb.clone(), None));
        v.push(exp(zb, 1, -1.0, zc.clone(), None));
        v.push(exp(
            zc,
            3,
            -3.0,
            st(near(c, k + 12), FREE),
            Some(Terminal::Timeout),
        ));
    }
    v
}

/// Under `Chain`, the fitted values rank the cheaper way into the aliased successor first
/// (both share its value); bounded by the returns they realised, the greedy policy takes the
/// way that works, as it does under `Returns`. Refitting a model's greedy values with the cap
/// gives the model fitted with it.
#[test]
fn realised_returns_bound_a_skill_whose_successor_only_looks_good() {
    let z = st([0.0, 0.0], FREE);
    let fit = |cap: GreedyCap| {
        let cfg = FunnelParams::default()
            .greedy_prior(GreedyPrior::Chain)
            .greedy_cap(cap)
            .check()
            .unwrap();
        FunnelModel::fit(&aliased_successor(), &cfg).unwrap().0
    };
    let pick = |m: &FunnelModel| m.greedy(&z, &mut QueryScratch::default()).unwrap();
    assert_eq!(pick(&fit(GreedyCap::None)), Some(SkillId(2)));
    let capped = fit(GreedyCap::RealisedReturns);
    assert_eq!(pick(&capped), Some(SkillId(0)));
    // The default rule values each way by what followed it, without a cap.
    let cfg = FunnelParams::default().check().unwrap();
    let returns = FunnelModel::fit(&aliased_successor(), &cfg).unwrap().0;
    assert_eq!(pick(&returns), Some(SkillId(0)));
    // The mean values are the same either way: only the greedy ones are bounded.
    for (a, b) in capped.funnels().iter().zip(fit(GreedyCap::None).funnels()) {
        assert_eq!(a.q, b.q);
        assert!(a.q_greedy.unwrap() <= b.q_greedy.unwrap() + 1e-9);
    }
    let refit = fit(GreedyCap::None)
        .with_greedy_cap(GreedyCap::RealisedReturns, &aliased_successor())
        .unwrap();
    assert_eq!(pick(&refit), Some(SkillId(0)));
    for (a, b) in refit.funnels().iter().zip(capped.funnels()) {
        let (qa, qb) = (a.q_greedy.unwrap(), b.q_greedy.unwrap());
        assert!((qa - qb).abs() < 1e-4, "{qa} vs {qb}");
    }
    // Without the cap the written model is what it was (the field is left out).
    assert!(
        !fit(GreedyCap::None)
            .to_ron()
            .unwrap()
            .contains("greedy_cap")
    );
}

/// Twenty episodes along five skills of reward -1 each, from (0, 0) through (10, 0), ...,
/// (40, 0) to the goal at (50, 0), and twenty of one skill straight to the goal at -6.
fn long_chain() -> Vec<Experience> {
    let mut v = Vec::new();
    for k in 0..20 {
        for i in 0..5u32 {
            let at = |j: u32| st(near([10.0 * f64::from(j), 0.0], k), FREE);
            let end = (i == 4).then_some(Terminal::Goal);
            v.push(exp(at(i), i, -1.0, at(i + 1), end));
        }
        let (a, g) = (st(near([0.0, 0.0], k + 7), FREE), near([50.0, 0.0], k + 7));
        v.push(exp(a, 5, -6.0, st(g, FREE), Some(Terminal::Goal)));
    }
    v
}

/// From A (0, 0), skill 0 leads to B (10, 0) in 20 episodes. In 3 of them skill 2 then reached
/// the goal (-1); in 17 skill 1 led to C (0, 20), where skill 3 ran out the time (-3). Skill 4
/// goes from A straight to the goal (-3.5) in 20 episodes.
fn lucky_successor() -> Vec<Experience> {
    let (a, b, c, g) = ([0.0, 0.0], [10.0, 0.0], [0.0, 20.0], [20.0, 0.0]);
    let mut v = Vec::new();
    for k in 0..20 {
        let (za, zb) = (st(near(a, k), FREE), st(near(b, k), FREE));
        v.push(exp(za, 0, -1.0, zb.clone(), None));
        if k < 3 {
            v.push(exp(zb, 2, -1.0, st(near(g, k), FREE), Some(Terminal::Goal)));
        } else {
            let zc = st(near(c, k), FREE);
            v.push(exp(zb, 1, -1.0, zc.clone(), None));
            let end = st(near(c, k + 20), FREE);
            v.push(exp(zc, 3, -3.0, end, Some(Terminal::Timeout)));
        }
        let za = st(near(a, k + 7), FREE);
        v.push(exp(
            za,
            4,
            -3.5,
            st(near(g, k + 7), FREE),
            Some(Terminal::Goal),
        ));
    }
    v
}

/// `Returns` values a skill by what followed it in its episodes, shrunk once: a long
/// well-sampled chain is charged once (where `Chain` charges it at every step and takes the
/// worse direct skill), and a successor that three lucky episodes make look good does not
/// lift its way in (where `Once` follows it).
#[test]
fn the_returns_prior_charges_a_long_chain_once_and_sees_what_followed_a_skill() {
    let z = st([0.0, 0.0], FREE);
    let pick = |rule: GreedyPrior, log: &[Experience]| {
        let cfg = FunnelParams::default().greedy_prior(rule).check().unwrap();
        let (m, _) = FunnelModel::fit(log, &cfg).unwrap();
        m.greedy(&z, &mut QueryScratch::default()).unwrap()
    };
    // Floor -6 / 0.05 = -120. Chain: about -18 along the chain against (20 * -6 - 120) / 21
    // = -11.4 direct; Returns: (20 * -4.52 - 120) / 21 = -10.0 along the chain.
    let chain = long_chain();
    assert_eq!(pick(GreedyPrior::Chain, &chain), Some(SkillId(5)));
    assert_eq!(pick(GreedyPrior::Returns, &chain), Some(SkillId(0)));
    // Floor -70. Once: (20 * (-1 - 0.95) - 70) / 21 = -5.2 through B against -6.7 direct;
    // Returns: 17 of the 20 returns through B are about -56.
    let lucky = lucky_successor();
    assert_eq!(pick(GreedyPrior::Once, &lucky), Some(SkillId(0)));
    assert_eq!(pick(GreedyPrior::Chain, &lucky), Some(SkillId(4)));
    assert_eq!(pick(GreedyPrior::Returns, &lucky), Some(SkillId(4)));
    // Refitting a model's greedy values gives the model fitted with them.
    let fit = |rule: GreedyPrior| {
        let cfg = FunnelParams::default().greedy_prior(rule).check().unwrap();
        FunnelModel::fit(&chain, &cfg).unwrap().0
    };
    let refit = fit(GreedyPrior::Chain)
        .with_greedy_prior(1.0, GreedyPrior::Returns, &chain)
        .unwrap();
    for (a, b) in refit
        .funnels()
        .iter()
        .zip(fit(GreedyPrior::Returns).funnels())
    {
        let (qa, qb) = (a.q_greedy.unwrap(), b.q_greedy.unwrap());
        assert!((qa - qb).abs() < 1e-4, "{qa} vs {qb}");
    }
}

/// From A (0, 0), skill 0 leads to B (10, 0) in 20 episodes; from B the greedy skill is 2
/// (to the goal at -2, 20 samples), but 3 episodes took skill 1 (to the goal at -1, only
/// those 3 samples). Skill 4 goes from A straight to the goal at -2.9 (20 samples).
fn lucky_detour() -> Vec<Experience> {
    let (a, b, g) = ([0.0, 0.0], [10.0, 0.0], [20.0, 0.0]);
    let mut v = Vec::new();
    for k in 0..20 {
        let zb = st(near(b, k), FREE);
        v.push(exp(st(near(a, k), FREE), 0, -1.0, zb.clone(), None));
        let (skill, r) = if k < 3 { (1, -1.0) } else { (2, -2.0) };
        let goal = Some(Terminal::Goal);
        v.push(exp(zb, skill, r, st(near(g, k), FREE), goal));
        if k < 3 {
            let zb = st(near(b, k + 11), FREE);
            v.push(exp(zb, 2, -2.0, st(near(g, k + 11), FREE), goal));
        }
        let za = st(near(a, k + 7), FREE);
        v.push(exp(za, 4, -2.9, st(near(g, k + 7), FREE), goal));
    }
    v
}

/// The greedy values at (0, 0) of the model fitted on `log` with greedy rule `rule` and
/// timeouts that bootstrap (`fail_timeouts: false`), and the greedy choice there.
fn greedy_at_origin(
    log: &[Experience],
    rule: GreedyPrior,
) -> (Vec<(SkillId, f64)>, Option<SkillId>) {
    let params = FunnelParams::default().fail_timeouts(false);
    greedy_at_origin_with(log, params.greedy_prior(rule))
}

/// As [`greedy_at_origin`], with the model fitted under `params`.
fn greedy_at_origin_with(
    log: &[Experience],
    params: FunnelParams,
) -> (Vec<(SkillId, f64)>, Option<SkillId>) {
    let cfg = params.check().unwrap();
    let (m, _) = FunnelModel::fit(log, &cfg).unwrap();
    let mut scratch = QueryScratch::default();
    let z = st([0.0, 0.0], FREE);
    let at_a = m.greedy_values(&z, &mut scratch).unwrap().to_vec();
    (at_a, m.greedy(&z, &mut scratch).unwrap())
}

/// `GreedyReturns` follows a recorded episode only while it did what the greedy policy does.
/// Floor -2.9 / 0.05 = -58. At B the greedy skill is 2: (20 * -2 - 58) / 21 = -4.67 against
/// (3 * -1 - 58) / 4 = -15.25 for skill 1. `Returns` credits skill 0 with the 3 lucky
/// detours through skill 1: (20 * -2.76 - 58) / 21 = -5.39, above skill 4's
/// (20 * -2.9 - 58) / 21 = -5.52. `GreedyReturns` cuts those 3 episodes at B and bootstraps
/// from -4.67: skill 0 gets (20 * -3.28 - 58) / 21 = -5.89, and skill 4 is taken.
#[test]
fn greedy_returns_do_not_credit_a_skill_with_what_a_non_greedy_successor_realised() {
    let log = lucky_detour();
    let values = |rule: GreedyPrior| greedy_at_origin(&log, rule);
    let (returns, pick_returns) = values(GreedyPrior::Returns);
    let (greedy, pick_greedy) = values(GreedyPrior::GreedyReturns);
    assert_eq!(pick_returns, Some(SkillId(0)), "{returns:?}");
    assert_eq!(pick_greedy, Some(SkillId(4)), "{greedy:?}");
    let value =
        |vals: &[(SkillId, f64)], s: u32| vals.iter().find(|p| p.0 == SkillId(s)).unwrap().1;
    assert!((value(&returns, 0) - -5.39).abs() < 0.02, "{returns:?}");
    assert!((value(&greedy, 0) - -5.89).abs() < 0.02, "{greedy:?}");
    // Skill 4's episodes never leave the greedy policy: both rules give it the same value.
    assert!((value(&returns, 4) - value(&greedy, 4)).abs() < 1e-9);
}

/// At A (0, 0) skill 3 leaves the robot where it was (reward -0.5, 200 episodes cut off by
/// the time limit right after it), and skill 5 reaches the goal (reward -2, 3 samples).
/// Skill 9, far away at C (30, 30), reaches the goal at -3 and sets the floor -3 / 0.05 = -60.
fn repeat_in_place() -> Vec<Experience> {
    let (a, c, g) = ([0.0, 0.0], [30.0, 30.0], [20.0, 0.0]);
    let goal = Some(Terminal::Goal);
    let mut v = Vec::new();
    for k in 0..200 {
        let timeout = Some(Terminal::Timeout);
        v.push(exp(
            st(near(a, k), FREE),
            3,
            -0.5,
            st(near(a, k + 1), FREE),
            timeout,
        ));
    }
    for k in 0..3 {
        v.push(exp(
            st(near(a, k + 3), FREE),
            5,
            -2.0,
            st(near(g, k), FREE),
            goal,
        ));
        v.push(exp(
            st(near(c, k), FREE),
            9,
            -3.0,
            st(near(g, k + 5), FREE),
            goal,
        ));
    }
    v
}

/// `GreedyReturns` bootstraps skill 3's cut-off returns from the best value at their end,
/// skill 3's own: `v = (200 (-0.5 + 0.95 v) - 60) / 201`, so `v = -160 / 11 = -14.55`, above
/// skill 5's `(3 * -2 - 60) / 4 = -16.5`, and the greedy policy repeats skill 3 for ever.
/// `RepeatsFail` presumes the repeat fails: `(200 (-0.5 + 0.95 * -60) - 60) / 201 = -57.51`,
/// and skill 5 is taken.
#[test]
fn repeats_fail_does_not_value_a_skill_by_repeating_it_in_place() {
    let log = repeat_in_place();
    let values = |rule: GreedyPrior| greedy_at_origin(&log, rule);
    let value =
        |vals: &[(SkillId, f64)], s: u32| vals.iter().find(|p| p.0 == SkillId(s)).unwrap().1;
    let (greedy, pick_greedy) = values(GreedyPrior::GreedyReturns);
    let (fails, pick_fails) = values(GreedyPrior::RepeatsFail);
    assert_eq!(pick_greedy, Some(SkillId(3)), "{greedy:?}");
    assert_eq!(pick_fails, Some(SkillId(5)), "{fails:?}");
    assert!((value(&greedy, 3) - -14.55).abs() < 0.02, "{greedy:?}");
    assert!((value(&fails, 3) - -57.51).abs() < 0.02, "{fails:?}");
    for vals in [&greedy, &fails] {
        assert!((value(vals, 5) - -16.5).abs() < 0.02, "{vals:?}");
    }
}

/// At A (0, 0), skill 0 reaches the goal at -2 in 100 of 100 episodes. Skill 1, a shortcut,
/// reaches it at -1 in 96 of 100 and otherwise ends at D (30, 30), from where skill 8 reaches
/// the goal at -20: a return of -1 + 0.95 * -20 = -20. The floor is -20 / 0.05 = -400.
fn risky_shortcut() -> Vec<Experience> {
    let (a, d, g) = ([0.0, 0.0], [30.0, 30.0], [20.0, 0.0]);
    let goal = Some(Terminal::Goal);
    let mut v = Vec::new();
    for k in 0..100 {
        v.push(exp(
            st(near(a, k), FREE),
            0,
            -2.0,
            st(near(g, k), FREE),
            goal,
        ));
        if k % 25 == 0 {
            let zd = st(near(d, k / 25), FREE);
            v.push(exp(st(near(a, k + 3), FREE), 1, -1.0, zd.clone(), None));
            v.push(exp(zd, 8, -20.0, st(near(g, k + 1), FREE), goal));
        } else {
            v.push(exp(
                st(near(a, k + 3), FREE),
                1,
                -1.0,
                st(near(g, k + 2), FREE),
                goal,
            ));
        }
    }
    v
}

/// Without the penalty skill 1's shrunk value (96 * -1 + 4 * -20 - 400) / 101 = -5.703 beats
/// skill 0's (100 * -2 - 400) / 101 = -5.941. Skill 1's returns have mean -1.76 and spread
/// sd = sqrt(0.96 * 0.76^2 + 0.04 * 18.24^2) = 3.723, so one standard error lowers it by
/// 3.723 / sqrt(101) = 0.370 to -6.074, and skill 0, whose returns do not vary, is greedy.
#[test]
fn a_spread_penalty_keeps_a_risky_shortcut_from_outranking_a_sure_way() {
    let log = risky_shortcut();
    let at_a =
        |kappa| greedy_at_origin_with(&log, FunnelParams::default().greedy_spread_penalty(kappa));
    let (plain, pick_plain) = at_a(0.0);
    let (lower, pick_lower) = at_a(1.0);
    assert_eq!(pick_plain, Some(SkillId(1)), "{plain:?}");
    assert_eq!(pick_lower, Some(SkillId(0)), "{lower:?}");
    assert!((value_of(&plain, 1) - -5.703).abs() < 0.002, "{plain:?}");
    assert!((value_of(&lower, 1) - -6.074).abs() < 0.002, "{lower:?}");
    for vals in [&plain, &lower] {
        assert!((value_of(vals, 0) - -5.941).abs() < 0.002, "{vals:?}");
    }
}

#[test]
fn a_spread_penalty_is_checked() {
    let bad = |p: FunnelParams| match p.check() {
        Err(FunnelError::InvalidParam { field, .. }) => field,
        other => panic!("{other:?}"),
    };
    let p = FunnelParams::default();
    assert_eq!(
        bad(p.clone().greedy_spread_penalty(-1.0)),
        "greedy_spread_penalty"
    );
    assert_eq!(
        bad(p.clone().greedy_spread_penalty(f64::NAN)),
        "greedy_spread_penalty"
    );
    let chain = p.clone().greedy_prior(GreedyPrior::Chain);
    assert_eq!(
        bad(chain.clone().greedy_spread_penalty(1.0)),
        "greedy_spread_penalty"
    );
    assert!(chain.greedy_spread_penalty(0.0).check().is_ok());
}

/// At A (0, 0), skill 0 reaches the goal at -3 in 20 episodes; skill 1 reaches it at -1 in 16
/// of 20, and in the other 4 the time limit runs out after it at B (30, 30), from where skill
/// 8 reaches the goal at -2 (10 samples). The floor is -3 / 0.05 = -60.
fn timed_out_shortcut() -> Vec<Experience> {
    let (a, b, g) = ([0.0, 0.0], [30.0, 30.0], [20.0, 0.0]);
    let goal = Some(Terminal::Goal);
    let mut v = Vec::new();
    for k in 0..20 {
        v.push(exp(
            st(near(a, k), FREE),
            0,
            -3.0,
            st(near(g, k), FREE),
            goal,
        ));
        let (zn, end) = if k % 5 == 0 {
            (st(near(b, k / 5), FREE), Some(Terminal::Timeout))
        } else {
            (st(near(g, k + 1), FREE), goal)
        };
        v.push(exp(st(near(a, k + 3), FREE), 1, -1.0, zn, end));
    }
    for k in 0..10 {
        v.push(exp(
            st(near(b, k + 20), FREE),
            8,
            -2.0,
            st(near(g, k + 30), FREE),
            goal,
        ));
    }
    v
}

/// Bootstrapping, the 4 timed-out returns are -1 + 0.95 (10 * -2 - 60) / 11 = -7.91, and
/// skill 1 gets (16 * -1 + 4 * -7.91 - 60) / 21 = -5.126, above skill 0's (20 * -3 - 60) / 21
/// = -5.714. Counted as failures they are -1 + 0.95 * -60 = -58: skill 1 gets
/// (16 * -1 + 4 * -58 - 60) / 21 = -14.667, and skill 0 is greedy. `fail_timeouts` gives the
/// greedy values the same numbers, whatever `greedy_timeouts` says.
#[test]
fn greedy_timeouts_fail_count_a_timed_out_episode_as_a_failure() {
    let log = timed_out_shortcut();
    let booting = FunnelParams::default().fail_timeouts(false);
    let at_a = |timeouts| greedy_at_origin_with(&log, booting.clone().greedy_timeouts(timeouts));
    let (boot, pick_boot) = at_a(GreedyTimeouts::Bootstrap);
    let (fail, pick_fail) = at_a(GreedyTimeouts::Fail);
    for timeouts in [GreedyTimeouts::Bootstrap, GreedyTimeouts::Fail] {
        let params = FunnelParams::default().fail_timeouts(true);
        let (vals, pick) = greedy_at_origin_with(&log, params.greedy_timeouts(timeouts));
        assert_eq!(pick, Some(SkillId(0)), "{vals:?}");
        assert!((value_of(&vals, 1) - -14.667).abs() < 0.002, "{vals:?}");
    }
    assert_eq!(pick_boot, Some(SkillId(1)), "{boot:?}");
    assert_eq!(pick_fail, Some(SkillId(0)), "{fail:?}");
    assert!((value_of(&boot, 1) - -5.126).abs() < 0.002, "{boot:?}");
    assert!((value_of(&fail, 1) - -14.667).abs() < 0.002, "{fail:?}");
    for vals in [&boot, &fail] {
        assert!((value_of(vals, 0) - -5.714).abs() < 0.002, "{vals:?}");
    }
    let chain = FunnelParams::default().greedy_prior(GreedyPrior::Chain);
    match chain.greedy_timeouts(GreedyTimeouts::Fail).check() {
        Err(FunnelError::InvalidParam { field, .. }) => assert_eq!(field, "greedy_timeouts"),
        other => panic!("{other:?}"),
    }
}

/// The value of skill `s` among `vals`.
fn value_of(vals: &[(SkillId, f64)], s: u32) -> f64 {
    vals.iter().find(|p| p.0 == SkillId(s)).unwrap().1
}

/// At A (0, 0) skill 0 reaches the goal in 10 episodes; in 10 others it leaves the robot at
/// A, is tried again there and leaves it at A once more, and the time runs out. Skill 1
/// goes from A to M (10, 0) in 10 episodes of its own, and skill 2 from M to the goal. Every
/// reward is -1, so the floor is -1 / 0.05 = -20.
fn retried_in_place() -> Vec<Experience> {
    let (a, m, g) = ([0.0, 0.0], [10.0, 0.0], [20.0, 0.0]);
    let goal = Some(Terminal::Goal);
    let mut v = Vec::new();
    for k in 0..10 {
        v.push(exp(
            st(near(a, k), FREE),
            0,
            -1.0,
            st(near(g, k), FREE),
            goal,
        ));
        let again = st(near(a, k + 10), FREE);
        v.push(exp(st(near(a, k + 20), FREE), 0, -1.0, again.clone(), None));
        let end = st(near(a, k + 30), FREE);
        v.push(exp(again, 0, -1.0, end, Some(Terminal::Timeout)));
        v.push(exp(
            st(near(a, k + 40), FREE),
            1,
            -1.0,
            st(near(m, k), FREE),
            None,
        ));
        v.push(exp(
            st(near(m, k + 10), FREE),
            2,
            -1.0,
            st(near(g, k + 10), FREE),
            goal,
        ));
    }
    v
}

/// Skill 2 at M: `(10 * -1 - 20) / 11 = -2.727`; skill 1 bootstraps from it: `(10 (-1 +
/// 0.95 * -2.727) - 20) / 11 = -5.083`. With one value per funnel, skill 0's 30 experiences
/// (10 at the goal, 10 followed into the retry, 10 retries that bootstrap from skill 0
/// itself) give `v = (-39.5 + 18.525 v - 20) / 31`, `v = -4.770`: skill 0 is greedy, before
/// and after a try. With a retry value, the 10 retries form it and end in skill 1's value:
/// `-1 + 0.95 * -5.083 = -5.829`, and so do the first tries they followed (cut there, skill
/// 1 being greedy after one try); skill 0 gets `(-10 + 10 * -5.829 - 20) / 21 = -4.204` for
/// a first try and `(10 * -5.829 - 4.204) / 11 = -5.681` for a retry, below skill 1.
#[test]
fn retry_values_value_a_retry_by_what_the_records_retries_realised() {
    let log = retried_in_place();
    let fit = |n: usize| {
        let cfg = FunnelParams::default()
            .greedy_retry_values(n)
            .fail_timeouts(false)
            .check()
            .unwrap();
        FunnelModel::fit(&log, &cfg).unwrap().0
    };
    let mut scratch = QueryScratch::default();
    let z = st([0.0, 0.0], FREE);
    let tried_0 = |_: usize, s: SkillId| usize::from(s == SkillId(0));
    let one = fit(0);
    let first = one.greedy_values(&z, &mut scratch).unwrap().to_vec();
    assert!((value_of(&first, 0) - -4.770).abs() < 0.002, "{first:?}");
    assert!((value_of(&first, 1) - -5.083).abs() < 0.002, "{first:?}");
    assert_eq!(
        one.greedy_after(&z, tried_0, &mut scratch).unwrap(),
        Some(SkillId(0))
    );
    let two = fit(1);
    let first = two.greedy_values(&z, &mut scratch).unwrap().to_vec();
    let again = two
        .greedy_values_after(&z, tried_0, &mut scratch)
        .unwrap()
        .to_vec();
    assert!((value_of(&first, 0) - -4.204).abs() < 0.002, "{first:?}");
    assert!((value_of(&again, 0) - -5.681).abs() < 0.002, "{again:?}");
    assert!((value_of(&again, 1) - -5.083).abs() < 0.002, "{again:?}");
    assert_eq!(two.greedy(&z, &mut scratch).unwrap(), Some(SkillId(0)));
    assert_eq!(
        two.greedy_after(&z, tried_0, &mut scratch).unwrap(),
        Some(SkillId(1))
    );
    // A second level has no third tries to learn from: it keeps the level below.
    let three = fit(2);
    let f0 = three
        .funnels()
        .iter()
        .find(|f| f.skill == SkillId(0))
        .unwrap();
    assert_eq!(f0.q_retries.len(), 2);
    assert!((f0.q_retries[0] - -5.681).abs() < 0.002, "{f0:?}");
    assert!((f0.q_retries[1] - f0.q_retries[0]).abs() < 1e-9, "{f0:?}");
    // The retry values are written with the model and read back.
    let back = FunnelModel::from_ron(&two.to_ron().unwrap()).unwrap();
    assert_eq!(back.funnels(), two.funnels());
    assert!(one.funnels().iter().all(|f| f.q_retries.is_empty()));
}

#[test]
fn retry_values_are_checked_and_apply_to_the_rules_from_returns() {
    let p = FunnelParams::default();
    match p.clone().greedy_retry_values(17).check() {
        Err(FunnelError::InvalidParam { field, .. }) => assert_eq!(field, "greedy_retry_values"),
        other => panic!("{other:?}"),
    }
    assert!(p.clone().greedy_retry_values(16).check().is_ok());
    assert_eq!(p.retry_levels(), 1);
    let levels = |q: FunnelParams| q.greedy_retry_values(2).check().unwrap().retry_levels();
    assert_eq!(levels(p.clone().greedy_prior(GreedyPrior::Returns)), 2);
    assert_eq!(levels(p.clone().greedy_prior(GreedyPrior::Chain)), 0);
    assert_eq!(levels(p.clone().greedy_prior(GreedyPrior::Once)), 0);
    assert_eq!(levels(p.clone().greedy_prior(GreedyPrior::RepeatsFail)), 0);
    assert_eq!(levels(p.clone().greedy_prior_count(0.0)), 0);
    assert_eq!(levels(p.greedy_spread_penalty(1.0)), 0);
}
