//! One test per validation rule of `FunnelParams::check`, matching the field named.

use funnel_core::{FunnelConfig, FunnelError, FunnelParams};

fn field_of(p: FunnelParams) -> &'static str {
    match p.check() {
        Err(FunnelError::InvalidParam { field, .. }) => field,
        other => panic!("expected InvalidParam, got {other:?}"),
    }
}

#[test]
fn defaults_are_the_papers_and_valid() {
    let c = FunnelParams::default().check().unwrap();
    assert_eq!((c.eps_s, c.eps_phi, c.temperature), (2.0, 0.05, 1.0));
}

#[test]
fn each_rule_names_its_field() {
    let d = FunnelParams::default;
    assert_eq!(field_of(d().eps_s(0.0)), "eps_s");
    assert_eq!(field_of(d().eps_s(f64::NAN)), "eps_s");
    assert_eq!(field_of(d().eps_phi(-1.0)), "eps_phi");
    assert_eq!(field_of(d().eps_phi(f64::INFINITY)), "eps_phi");
    assert_eq!(field_of(d().min_samples(0)), "min_samples");
    assert_eq!(
        field_of(d().mode_distance_weight(-0.5)),
        "mode_distance_weight"
    );
    assert_eq!(field_of(d().cov_floor_pose(0.0)), "cov_floor_pose");
    assert_eq!(field_of(d().cov_floor_mode(f64::NAN)), "cov_floor_mode");
    assert_eq!(field_of(d().gamma(1.0)), "gamma");
    assert_eq!(field_of(d().gamma(-0.1)), "gamma");
    assert_eq!(field_of(d().gamma(f64::NAN)), "gamma");
    assert_eq!(field_of(d().alpha(0.0)), "alpha");
    assert_eq!(field_of(d().alpha(1.5)), "alpha");
    assert_eq!(field_of(d().tolerance(0.0)), "tolerance");
    assert_eq!(field_of(d().max_sweeps(0)), "max_sweeps");
    assert_eq!(field_of(d().novelty_quantile(1.0)), "novelty_quantile");
    assert_eq!(field_of(d().novelty_var_pose(-1.0)), "novelty_var_pose");
    assert_eq!(field_of(d().novelty_var_mode(0.0)), "novelty_var_mode");
    assert_eq!(field_of(d().temperature(0.0)), "temperature");
    assert_eq!(field_of(d().temperature(-1.0)), "temperature");
    assert_eq!(field_of(d().greedy_prior_count(-1.0)), "greedy_prior_count");
    assert_eq!(
        field_of(d().greedy_prior_count(f64::INFINITY)),
        "greedy_prior_count"
    );
}

#[test]
fn config_files_cannot_skip_validation() {
    // A partial file takes the defaults for the rest.
    let c: FunnelConfig = ron::from_str("(eps_s: 3.0)").unwrap();
    assert_eq!(c.eps_s, 3.0);
    assert_eq!(c.eps_phi, 0.05);
    let err = ron::from_str::<FunnelConfig>("(gamma: 1.0)").unwrap_err();
    assert!(err.to_string().contains("gamma"), "{err}");
    let err = ron::from_str::<FunnelParams>("(eps_z: 3.0)").unwrap_err();
    assert!(err.to_string().contains("eps_z"), "{err}");
    let text = ron::to_string(&FunnelParams::default().check().unwrap()).unwrap();
    assert_eq!(
        ron::from_str::<FunnelConfig>(&text).unwrap(),
        FunnelConfig::default()
    );
}

/// A configuration a person writes may still name a retired field at the value the learner
/// now always uses (it is dropped); any other value, or a retired variant, is refused with a
/// message that names it and the last commit that ran it. JSON (the Python package's route)
/// is read the same way.
#[test]
fn retired_fields_are_refused_unless_at_the_kept_value() {
    let kept = "(greedy_prior: GreedyReturns, greedy_cap: None, bootstrap_timeouts: true, \
                fail_timeouts: false, greedy_spread_penalty: 0, greedy_timeouts: Bootstrap, \
                weight_floor: 1e-9, gamma: 0.9)";
    let p: FunnelParams = ron::from_str(kept).unwrap();
    assert_eq!(p, FunnelParams::default().gamma(0.9));
    for (text, want) in [
        (
            "(greedy_prior: Once)",
            "`greedy_prior: Once` is no longer an option",
        ),
        (
            "(greedy_cap: RealisedReturns)",
            "`greedy_cap: RealisedReturns`",
        ),
        ("(fail_timeouts: true)", "`fail_timeouts: true`"),
        ("(bootstrap_timeouts: false)", "`bootstrap_timeouts: false`"),
        (
            "(greedy_spread_penalty: 0.5)",
            "`greedy_spread_penalty: 0.5`",
        ),
        ("(greedy_timeouts: Fail)", "`greedy_timeouts: Fail`"),
        ("(weight_floor: 0.001)", "`weight_floor: 0.001`"),
        ("(q_update: BatchGradient)", "`q_update: BatchGradient`"),
        ("(q_update: BatchAverage)", "`q_update: BatchAverage`"),
        ("(greedy_prior: Sometimes)", "variant named `Sometimes`"),
        ("(fail_timeouts: 1)", "`fail_timeouts: 1` is no longer"),
    ] {
        let err = ron::from_str::<FunnelParams>(text).unwrap_err().to_string();
        assert!(err.contains(want), "{text}: {err}");
        if !want.starts_with("variant") {
            assert!(
                err.contains("commit 689973c is the last that runs it"),
                "{err}"
            );
        }
    }
    let json: FunnelParams =
        serde_json::from_str(r#"{"greedy_prior": "GreedyReturns", "gamma": 0.9}"#).unwrap();
    assert_eq!(json, FunnelParams::default().gamma(0.9));
    let err = serde_json::from_str::<FunnelParams>(r#"{"greedy_cap": "RealisedReturns"}"#)
        .unwrap_err()
        .to_string();
    assert!(err.contains("`greedy_cap: RealisedReturns`"), "{err}");
    let written = ron::to_string(&FunnelParams::default()).unwrap();
    let keys: Vec<&str> = written
        .trim_matches(['(', ')'])
        .split(',')
        .map(|kv| kv.split(':').next().unwrap())
        .collect();
    assert_eq!(keys.len(), 20, "{written}");
    for retired in funnel_core::RETIRED_FUNNEL_FIELDS {
        assert!(!keys.contains(&retired.key.name), "{written}");
    }
}
