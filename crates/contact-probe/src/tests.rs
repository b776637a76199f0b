//! Mock-based tests: a point whose position is the desired position clamped by rigid (very
//! stiff) walls, so the expected `A` is known by hand.
#![allow(clippy::needless_range_loop)] // index loops read like the matrix algebra they check

use super::*;

/// A wall: `position[axis] <= at` (`upper`) or `>= at` (lower). Penetration of the desired
/// position beyond it shows up scaled by `COMPLIANCE` (a stiff wall against a soft controller).
#[derive(Clone, Copy)]
struct Wall {
    axis: usize,
    upper: bool,
    at: f64,
}

const COMPLIANCE: f64 = 0.02;

struct Mock {
    hold: Vec3,
    walls: Vec<Wall>,
    calls: usize,
}

impl Mock {
    fn new(hold: Vec3, walls: Vec<Wall>) -> Self {
        Self {
            hold,
            walls,
            calls: 0,
        }
    }

    fn actual(&self, desired: Vec3) -> Vec3 {
        let mut x = desired;
        for w in &self.walls {
            let beyond = if w.upper {
                x[w.axis] - w.at
            } else {
                w.at - x[w.axis]
            };
            if beyond > 0.0 {
                let sign = if w.upper { 1.0 } else { -1.0 };
                x[w.axis] = w.at + sign * COMPLIANCE * beyond;
            }
        }
        x
    }
}

#[derive(Debug, thiserror::Error)]
#[error("mock fault")]
struct Fault;

impl Perturb for Mock {
    type Error = Fault;

    fn perturb(&mut self, dx_d: Vec3) -> Result<Vec3, Fault> {
        self.calls += 1;
        let x0 = self.actual(self.hold);
        let d = [
            self.hold[0] + dx_d[0],
            self.hold[1] + dx_d[1],
            self.hold[2] + dx_d[2],
        ];
        let x = self.actual(d);
        Ok([x[0] - x0[0], x[1] - x0[1], x[2] - x0[2]])
    }
}

fn run(mock: &mut Mock) -> ProbeResult {
    probe(mock, &ProbeConfig::default()).expect("probe succeeds")
}

#[test]
fn free_space_gives_identity() {
    let mut m = Mock::new([1.0, 2.0, 3.0], vec![]);
    let r = run(&mut m);
    assert_eq!(m.calls, 6);
    for i in 0..3 {
        for j in 0..3 {
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((r.fit.a[i][j] - want).abs() < 1e-12, "A = {:?}", r.fit.a);
        }
    }
    assert!(r.fit.residual_cm < 1e-12);
    assert_eq!(r.mode(), r.fit.diag);
}

#[test]
fn touching_wall_normal_to_x_halves_the_x_entry() {
    // Resting against a wall at +x: pushing is blocked, pulling away is free.
    // By hand: a_xx = (0.5 * 0.02 * 0.5 + 0.5 * 0.5) / (2 * 0.25) = 0.51.
    let mut m = Mock::new(
        [0.0; 3],
        vec![Wall {
            axis: 0,
            upper: true,
            at: 0.0,
        }],
    );
    let r = run(&mut m);
    assert!((r.fit.diag[0] - 0.51).abs() < 1e-12, "{:?}", r.fit.diag);
    assert!((r.fit.diag[1] - 1.0).abs() < 1e-12);
    assert!((r.fit.diag[2] - 1.0).abs() < 1e-12);
    // One-sided contact is not linear: the residual says so.
    assert!(r.fit.residual_cm > 0.1);
}

#[test]
fn pressing_into_wall_normal_to_x_gives_small_x_entry() {
    // The hold position is 1 cm inside the wall (a skill that stopped against it): both
    // perturbations along x stay blocked.
    let mut m = Mock::new(
        [1.0, 0.0, 0.0],
        vec![Wall {
            axis: 0,
            upper: true,
            at: 0.0,
        }],
    );
    let r = run(&mut m);
    assert!(r.fit.diag[0] < 0.05, "{:?}", r.fit.diag);
    assert!(r.fit.diag[1] > 0.99 && r.fit.diag[2] > 0.99);
}

#[test]
fn slot_blocks_both_axes_across_it() {
    // A slot along x: y and z are walled in on both sides (0.1 cm clearance), x is free.
    let walls = vec![
        Wall {
            axis: 1,
            upper: true,
            at: 0.05,
        },
        Wall {
            axis: 1,
            upper: false,
            at: -0.05,
        },
        Wall {
            axis: 2,
            upper: true,
            at: 0.05,
        },
        Wall {
            axis: 2,
            upper: false,
            at: -0.05,
        },
    ];
    let mut m = Mock::new([0.0; 3], walls);
    let r = run(&mut m);
    assert!((r.fit.diag[0] - 1.0).abs() < 1e-12);
    assert!(
        r.fit.diag[1] < 0.15 && r.fit.diag[2] < 0.15,
        "{:?}",
        r.fit.diag
    );
    for i in 0..3 {
        for j in 0..3 {
            if i != j {
                assert!(r.fit.a[i][j].abs() < 1e-12);
            }
        }
    }
}

#[test]
fn known_map_is_recovered_with_small_residual() {
    // An arbitrary A applied exactly to a non-axis perturbation set.
    let a = [[0.9, 0.1, -0.2], [0.05, 0.3, 0.0], [0.0, -0.1, 1.2]];
    let dx_d = [
        [1.0, 0.2, 0.0],
        [-0.3, 1.0, 0.5],
        [0.1, -0.4, 1.0],
        [0.7, 0.7, -0.7],
    ];
    let samples: Vec<Sample> = dx_d
        .iter()
        .map(|d| Sample {
            dx_d: *d,
            dx: [0, 1, 2].map(|i| (0..3).map(|j| a[i][j] * d[j]).sum()),
        })
        .collect();
    let f = fit(&samples, 1e-6).expect("fit");
    for i in 0..3 {
        for j in 0..3 {
            assert!((f.a[i][j] - a[i][j]).abs() < 1e-12);
        }
    }
    assert!(f.residual_cm < 1e-12);
}

#[test]
fn degenerate_perturbation_set_is_an_error() {
    let planar = ProbeParams::default().perturbations(vec![
        [0.5, 0.0, 0.0],
        [-0.5, 0.0, 0.0],
        [0.0, 0.5, 0.0],
        [0.0, -0.5, 0.0],
    ]);
    match planar.check() {
        Err(ConfigError::Degenerate(FitError::RankDeficient {
            singular_values, ..
        })) => {
            assert_eq!(singular_values[2], 0.0)
        }
        other => panic!("expected a rank-deficient set, got {other:?}"),
    }
    let two = ProbeParams::default().perturbations(vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    assert!(matches!(
        two.check(),
        Err(ConfigError::Degenerate(FitError::TooFewSamples {
            samples: 2
        }))
    ));
    // The fit itself refuses too (samples built by hand, not through a config).
    let samples =
        [[1.0, 1.0, 0.0], [2.0, 2.0, 0.0], [0.0, 0.0, 1.0]].map(|d| Sample { dx_d: d, dx: d });
    assert!(matches!(
        fit(&samples, 1e-6),
        Err(FitError::RankDeficient { .. })
    ));
}

#[test]
fn each_validation_rule_names_its_field() {
    assert!(matches!(
        ProbeParams::default().size_cm(0.0).check(),
        Err(ConfigError::OutOfRange {
            field: "size_cm",
            ..
        })
    ));
    assert!(matches!(
        ProbeParams::default().size_cm(f64::NAN).check(),
        Err(ConfigError::OutOfRange {
            field: "size_cm",
            ..
        })
    ));
    let p = ProbeParams {
        rank_tolerance: 0.0,
        ..ProbeParams::default()
    };
    assert!(matches!(
        p.check(),
        Err(ConfigError::OutOfRange {
            field: "rank_tolerance",
            ..
        })
    ));
    let p = ProbeParams::default().perturbations(vec![
        [1.0, 0.0, 0.0],
        [0.0, f64::INFINITY, 0.0],
        [0.0, 0.0, 1.0],
    ]);
    assert_eq!(
        p.check(),
        Err(ConfigError::NonFinitePerturbation { index: 1 })
    );
}

#[test]
fn non_finite_observation_is_an_error_not_nan() {
    let samples = [
        Sample {
            dx_d: [1.0, 0.0, 0.0],
            dx: [f64::NAN, 0.0, 0.0],
        },
        Sample {
            dx_d: [0.0, 1.0, 0.0],
            dx: [0.0, 1.0, 0.0],
        },
        Sample {
            dx_d: [0.0, 0.0, 1.0],
            dx: [0.0, 0.0, 1.0],
        },
    ];
    assert!(matches!(
        fit(&samples, 1e-6),
        Err(FitError::NonFinite { index: 0, .. })
    ));
}

#[test]
fn target_errors_carry_the_perturbation() {
    struct Failing(usize);
    impl Perturb for Failing {
        type Error = Fault;
        fn perturb(&mut self, dx_d: Vec3) -> Result<Vec3, Fault> {
            self.0 += 1;
            if self.0 == 3 { Err(Fault) } else { Ok(dx_d) }
        }
    }
    match probe(&mut Failing(0), &ProbeConfig::default()) {
        Err(ProbeError::Target { index: 2, dx_d, .. }) => assert_eq!(dx_d, [0.0, 0.5, 0.0]),
        other => panic!("expected the third perturbation to fail, got {other:?}"),
    }
}

#[test]
fn params_round_trip_through_ron() {
    let p = ProbeParams::default().size_cm(0.8);
    let text = ron::to_string(&p).expect("serialise");
    let back: ProbeParams = ron::from_str(&text).expect("parse");
    assert_eq!(p, back);
    let partial: ProbeParams = ron::from_str("(size_cm: 0.25)").expect("defaults fill the rest");
    assert_eq!(
        partial.check().expect("valid").perturbations()[0],
        [0.25, 0.0, 0.0]
    );
}
