//! The learned model: validation, a chain whose values are known by hand, an end-to-end task
//! with two error modes, serialisation, and bad input.

use funnel_core::synthetic::ChainSpec;
use funnel_core::{
    AugmentedState, Experience, FunnelError, FunnelModel, FunnelParams, QUpdate, QueryScratch,
    RegionOrigin, SkillGate, SkillId, Terminal,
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
    for rule in [QUpdate::TargetAverage, QUpdate::PerSample] {
        for gate in [SkillGate::Region, SkillGate::Literal] {
            let cfg = FunnelParams::default()
                .q_update(rule)
                .gate(gate)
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

/// A timeout is not a state of the MDP: the experience cut off by it bootstraps, so its
/// funnel's value is not that of a goal (docs/DECISIONS.md, section 5).
#[test]
fn timeouts_bootstrap() {
    // The last experience from B times out instead of reaching the goal.
    let mut v = chain();
    let last = v.len() - 1;
    v[last].terminal = Some(Terminal::Timeout);
    let cfg = FunnelParams::default().tolerance(1e-12).check().unwrap();
    let (model, _) = FunnelModel::fit(&v, &cfg).unwrap();
    let mut s = QueryScratch::default();
    let qb = model
        .q_value(&st([10.0, 0.0], FREE), SkillId(1), &mut s)
        .unwrap()
        .unwrap();
    // Without bootstrap every experience of (B, a1) would have target -2.
    assert!((qb + 2.0).abs() > 1e-6, "{qb}");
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
/// reads as the same model as its version 2 form, and is written back as version 3 with
/// every field and without the retired fields it holds at the values the learner now always
/// uses. (The fixture was written with `greedy_prior: Chain`, retired since; it says
/// `GreedyReturns` here, and
/// [`retired_fields_in_a_model_file_are_refused_unless_at_the_kept_value`] checks the
/// refusal of `Chain`.)
#[test]
fn version_1_model_files_are_read() {
    let v1 = include_str!("data/model-v1.ron");
    let old = FunnelModel::from_ron(v1).unwrap();
    let retired = [
        "successor_threshold: 0.1",
        "p_gen: 0.1",
        "bootstrap_timeouts: true",
        "weight_floor: 1e-9",
        "greedy_prior: GreedyReturns",
    ];
    let v2: String = v1
        .replacen("format_version: 1", "format_version: 2", 1)
        .lines()
        .filter(|l| !retired.iter().any(|r| l.contains(r)))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(old, FunnelModel::from_ron(&v2).unwrap());
    assert_eq!(old.config().greedy_retry_values, 0);
    let written = old.to_ron().unwrap();
    assert_every_field_written(&written, old.funnels().len());
    assert_eq!(FunnelModel::from_ron(&written).unwrap(), old);
}

/// Version 3 writes every field: the version, the retry values and each funnel's greedy and
/// retry values, also where they are 0, none or empty.
fn assert_every_field_written(text: &str, funnels: usize) {
    assert!(text.contains("format_version: 3,"), "{text}");
    assert!(text.contains("greedy_retry_values: "), "{text}");
    assert_eq!(text.matches("q_greedy: ").count(), funnels, "{text}");
    assert_eq!(text.matches("q_retries: ").count(), funnels, "{text}");
}

/// A version 2 file of the last build that wrote it (tests/data/model-v2.ron, commit cce5abc:
/// 60 experiences of the synthetic chain, seed 60, retry values 0, so that it leaves out
/// every funnel's empty `q_retries`) reads as the model this build fits to the same data,
/// and is written back as version 3 with every field. A version 2 file without
/// `greedy_retry_values` (the builds before retry values) reads them as 0.
#[test]
fn version_2_model_files_are_read() {
    let v2 = include_str!("data/model-v2.ron");
    assert!(!v2.contains("q_retries"), "the fixture shows the omission");
    let old = FunnelModel::from_ron(v2).unwrap();
    let data = ChainSpec::default().experiences(60, &mut ChaCha8Rng::seed_from_u64(60));
    let cfg = FunnelParams::default()
        .greedy_retry_values(0)
        .check()
        .unwrap();
    assert_eq!(old, FunnelModel::fit(&data, &cfg).unwrap().0);
    assert_every_field_written(&old.to_ron().unwrap(), old.funnels().len());
    let line = "greedy_retry_values: 0,";
    let left_out = FunnelModel::from_ron(&v2.replacen(line, "", 1)).unwrap();
    assert_eq!(left_out, old);
}

/// A model file may hold a retired field at the value the learner now always uses; any other
/// value is refused with a message naming the field, its value and the last commit that ran
/// it, and so is a retired variant of `q_update`.
#[test]
fn retired_fields_in_a_model_file_are_refused_unless_at_the_kept_value() {
    let v1 = include_str!("data/model-v1.ron");
    let kept = FunnelModel::from_ron(v1).unwrap();
    let cases = [
        (
            "greedy_prior: GreedyReturns,",
            "greedy_prior: Chain,",
            "`greedy_prior: Chain`",
        ),
        (
            "bootstrap_timeouts: true,",
            "bootstrap_timeouts: false,",
            "`bootstrap_timeouts: false`",
        ),
        (
            "weight_floor: 1e-9,",
            "weight_floor: 0.0,",
            "`weight_floor: 0`",
        ),
        (
            "q_update: TargetAverage,",
            "q_update: BatchAverage,",
            "`q_update: BatchAverage`",
        ),
    ];
    for (line, retired, want) in cases {
        refused_with_line(v1, (line, retired), want);
        refused_with_line(
            v1,
            (line, retired),
            "commit 689973c is the last that runs it",
        );
    }
    let added = [
        "greedy_cap: None,",
        "greedy_spread_penalty: 0.0,",
        "greedy_timeouts: Bootstrap,",
        "fail_timeouts: false,",
    ];
    for line in added {
        let text = v1.replacen("gate: Region,", &format!("gate: Region, {line}"), 1);
        assert_eq!(FunnelModel::from_ron(&text).unwrap(), kept, "{line}");
    }
    let refused = [
        (
            "greedy_cap: RealisedReturns,",
            "`greedy_cap: RealisedReturns`",
        ),
        ("greedy_spread_penalty: 1.0,", "`greedy_spread_penalty: 1`"),
        ("greedy_timeouts: Fail,", "`greedy_timeouts: Fail`"),
        ("fail_timeouts: true,", "`fail_timeouts: true`"),
        ("greedy_cap: Sometimes,", "variant named `Sometimes`"),
    ];
    for (line, want) in refused {
        let with = format!("gate: Region, {line}");
        refused_with_line(v1, ("gate: Region,", with.as_str()), want);
    }
}

/// A version 3 file says its retry values; one a person edited to leave them out reads the
/// default, as a configuration does, while a version 2 file without them reads 0 (the
/// builds that wrote those left them out when 0); a value that is no count is refused.
#[test]
fn retry_values_left_out_read_by_the_files_version() {
    let cfg = FunnelParams::default().check().unwrap();
    let (m, _) = FunnelModel::fit(&retried_in_place(), &cfg).unwrap();
    let text = m.to_ron().unwrap();
    assert_eq!(FunnelModel::from_ron(&text).unwrap(), m);
    let line = "greedy_retry_values: 1,";
    assert!(text.contains(line), "{text}");
    let edited = FunnelModel::from_ron(&text.replacen(line, "", 1)).unwrap();
    assert_eq!(edited.config().greedy_retry_values, 1);
    let v2 = text
        .replacen(line, "", 1)
        .replacen("format_version: 3", "format_version: 2", 1);
    assert_eq!(
        FunnelModel::from_ron(&v2)
            .unwrap()
            .config()
            .greedy_retry_values,
        0
    );
    let half = text.replacen(line, "greedy_retry_values: 0.5,", 1);
    match FunnelModel::from_ron(&half) {
        Err(FunnelError::InvalidModel { reason }) => {
            assert!(reason.contains("`greedy_retry_values`: 0.5"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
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
fn malformed_model_files_are_rejected_with_position() {
    let data = chain();
    let (m, _) = FunnelModel::fit(&data, &FunnelParams::default().check().unwrap()).unwrap();
    let text = m.to_ron().unwrap();
    let truncated = &text[..text.len() / 2];
    match FunnelModel::from_ron(truncated) {
        Err(FunnelError::ModelParse { line, .. }) => assert!(line > 1),
        other => panic!("{other:?}"),
    }
    let wrong_version = text.replacen("format_version: 3", "format_version: 99", 1);
    let refused = FunnelModel::from_ron(&wrong_version).unwrap_err();
    assert_eq!(
        refused,
        FunnelError::UnsupportedVersion {
            found: 99,
            expected: 3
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

/// The greedy values value each way by what followed it: the cheaper way into the aliased
/// successor, which then always fails, is not taken, though it shares the successor's
/// value in the mean values.
#[test]
fn greedy_values_see_what_followed_a_skill_whose_successor_only_looks_good() {
    let (vals, pick) = greedy_at_origin(&aliased_successor());
    assert_eq!(pick, Some(SkillId(0)), "{vals:?}");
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

/// The greedy values value a skill by what followed it in its episodes, shrunk once: a long
/// well-sampled chain is charged once, not at every step (floor -6 / 0.05 = -120: about
/// (20 * -4.52 - 120) / 21 = -10.0 along the chain against (20 * -6 - 120) / 21 = -11.4
/// direct), and a successor that three lucky episodes make look good does not lift its way
/// in (floor -70: 17 of the 20 returns through B are about -56).
#[test]
fn greedy_values_charge_a_long_chain_once_and_see_what_followed_a_skill() {
    let (vals, pick) = greedy_at_origin(&long_chain());
    assert_eq!(pick, Some(SkillId(0)), "{vals:?}");
    let (vals, pick) = greedy_at_origin(&lucky_successor());
    assert_eq!(pick, Some(SkillId(4)), "{vals:?}");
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

/// The greedy values at (0, 0) of the model fitted on `log` with the default parameters, and
/// the greedy choice there.
fn greedy_at_origin(log: &[Experience]) -> (Vec<(SkillId, f64)>, Option<SkillId>) {
    greedy_at_origin_with(log, FunnelParams::default())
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

/// The greedy values follow a recorded episode only while it did what the greedy policy
/// does. Floor -2.9 / 0.05 = -58. At B the greedy skill is 2: (20 * -2 - 58) / 21 = -4.67
/// against (3 * -1 - 58) / 4 = -15.25 for skill 1. Crediting skill 0 with the 3 lucky
/// detours through skill 1 would give (20 * -2.76 - 58) / 21 = -5.39, above skill 4's
/// (20 * -2.9 - 58) / 21 = -5.52; cut at B, those 3 episodes bootstrap from -4.67, skill 0
/// gets (20 * -3.28 - 58) / 21 = -5.89, and skill 4 is taken.
#[test]
fn greedy_values_do_not_credit_a_skill_with_what_a_non_greedy_successor_realised() {
    let (greedy, pick) = greedy_at_origin(&lucky_detour());
    assert_eq!(pick, Some(SkillId(4)), "{greedy:?}");
    assert!((value_of(&greedy, 0) - -5.89).abs() < 0.02, "{greedy:?}");
    assert!((value_of(&greedy, 4) - -5.52).abs() < 0.02, "{greedy:?}");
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

/// The greedy values bootstrap skill 3's cut-off returns from the best value at their end,
/// skill 3's own: `v = (200 (-0.5 + 0.95 v) - 60) / 201`, so `v = -160 / 11 = -14.55`, above
/// skill 5's `(3 * -2 - 60) / 4 = -16.5`. Without retry values the greedy policy would
/// repeat skill 3 for ever; the record holds no retries of it, so its retry value is its
/// first-try value (presuming a repeat fails instead condemns every skill that sometimes
/// ends where it started, docs/DECISIONS.md section 23).
#[test]
fn greedy_values_bootstrap_a_repeat_in_place_from_itself() {
    let (greedy, pick) = greedy_at_origin(&repeat_in_place());
    assert_eq!(pick, Some(SkillId(3)), "{greedy:?}");
    assert!((value_of(&greedy, 3) - -14.55).abs() < 0.02, "{greedy:?}");
    assert!((value_of(&greedy, 5) - -16.5).abs() < 0.02, "{greedy:?}");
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

/// The 4 timed-out returns bootstrap: -1 + 0.95 (10 * -2 - 60) / 11 = -7.91, and skill 1
/// gets (16 * -1 + 4 * -7.91 - 60) / 21 = -5.126, above skill 0's (20 * -3 - 60) / 21 =
/// -5.714 (counting them as failures was measured and not adopted, docs/DECISIONS.md
/// sections 25 and 27).
#[test]
fn greedy_values_bootstrap_a_timed_out_episode() {
    let (vals, pick) = greedy_at_origin(&timed_out_shortcut());
    assert_eq!(pick, Some(SkillId(1)), "{vals:?}");
    assert!((value_of(&vals, 1) - -5.126).abs() < 0.002, "{vals:?}");
    assert!((value_of(&vals, 0) - -5.714).abs() < 0.002, "{vals:?}");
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
            .check()
            .unwrap();
        FunnelModel::fit(&log, &cfg).unwrap().0
    };
    let mut scratch = QueryScratch::default();
    let z = st([0.0, 0.0], FREE);
    // The deployed policy's first and second choice at A in one episode, and the values it
    // ranked for the second; a reset forgets the first try.
    let twice = |m: &FunnelModel| {
        let mut policy = m.policy();
        let first = policy.select(&z).unwrap();
        let again = policy.values(&z).unwrap().to_vec();
        let second = policy.select(&z).unwrap();
        policy.reset();
        assert_eq!(policy.select(&z).unwrap(), first);
        (first, second, again)
    };
    let one = fit(0);
    let first = one.greedy_values(&z, &mut scratch).unwrap().to_vec();
    assert!((value_of(&first, 0) - -4.770).abs() < 0.002, "{first:?}");
    assert!((value_of(&first, 1) - -5.083).abs() < 0.002, "{first:?}");
    assert_eq!(twice(&one).0, Some(SkillId(0)));
    assert_eq!(twice(&one).1, Some(SkillId(0)));
    let two = fit(1);
    let first = two.greedy_values(&z, &mut scratch).unwrap().to_vec();
    let (pick, pick_again, again) = twice(&two);
    assert!((value_of(&first, 0) - -4.204).abs() < 0.002, "{first:?}");
    assert!((value_of(&again, 0) - -5.681).abs() < 0.002, "{again:?}");
    assert!((value_of(&again, 1) - -5.083).abs() < 0.002, "{again:?}");
    assert_eq!(two.greedy(&z, &mut scratch).unwrap(), Some(SkillId(0)));
    assert_eq!((pick, pick_again), (Some(SkillId(0)), Some(SkillId(1))));
    let region = two.current_region(&z, &mut scratch).unwrap();
    let mut policy = two.policy();
    policy.select(&z).unwrap();
    assert_eq!(policy.tries(region, SkillId(0)), 1);
    assert_eq!(policy.tries(region, SkillId(1)), 0);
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
fn retry_values_are_checked_and_need_greedy_values() {
    let p = FunnelParams::default();
    match p.clone().greedy_retry_values(17).check() {
        Err(FunnelError::InvalidParam { field, .. }) => assert_eq!(field, "greedy_retry_values"),
        other => panic!("{other:?}"),
    }
    assert!(p.clone().greedy_retry_values(16).check().is_ok());
    assert_eq!(p.retry_levels(), 1);
    let levels = |q: FunnelParams| q.greedy_retry_values(2).check().unwrap().retry_levels();
    assert_eq!(levels(p.clone()), 2);
    assert_eq!(levels(p.greedy_prior_count(0.0)), 0);
}

/// A value fit cut off by `max_sweeps` says so ([`FitReport::warnings`]), for the mean and
/// the greedy values alike; one that converged says nothing.
#[test]
fn a_value_fit_that_did_not_converge_is_a_warning() {
    let data = chain();
    let fit = |p: FunnelParams| FunnelModel::fit(&data, &p.check().unwrap()).unwrap().1;
    assert_eq!(fit(FunnelParams::default()).warnings(), Vec::<String>::new());
    let cut = fit(FunnelParams::default().max_sweeps(1));
    let w = cut.warnings();
    assert_eq!(w.len(), 2, "{w:?}");
    assert!(w[0].starts_with("the mean values did not converge in 1 sweeps"), "{w:?}");
    assert!(w[1].starts_with("the greedy values did not converge"), "{w:?}");
    assert!(!cut.q_fit.converged && !cut.greedy_fit.unwrap().converged);
}
