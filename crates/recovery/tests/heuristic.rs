//! Successor/predecessor sets and candidate filters on hand-made experiences (the expected
//! sets are read off the task graph drawn below, by hand).
//!
//! ```text
//!   S (0,0) --a0--> A (10,0) --a1--> B (20,0) --a2--> goal        (6 of 8 episodes)
//!                            \-a1--> E (20,8) --a2--> E (stuck)   (2 of 8 episodes)
//! ```

use funnel_core::{AugmentedState, Experience, FunnelModel, FunnelParams, SkillId, Terminal};
use recovery::heuristic::{candidates, propose};
use recovery::{
    Node, RecoveryRule, Rejection, SkillLibrary, SuccessorGraph, TrainerConfig, TrainerParams,
};

const S: [f64; 2] = [0.0, 0.0];
const A: [f64; 2] = [10.0, 0.0];
const B: [f64; 2] = [20.0, 0.0];
const E: [f64; 2] = [20.0, 8.0];
const G: [f64; 2] = [30.0, 0.0];

mod common;
use common::{jit, jittered};

fn z(p: [f64; 2], k: usize, i: usize) -> AugmentedState {
    AugmentedState::new(jittered(p, k, i), vec![], vec![1.0 + jit(k, i + 2) * 0.1])
}

fn exp(
    from: [f64; 2],
    skill: u32,
    to: [f64; 2],
    reward: f64,
    terminal: Option<Terminal>,
    k: usize,
    i: usize,
) -> Experience {
    Experience {
        z: z(from, k, i),
        skill: SkillId(skill),
        reward,
        z_next: z(to, k, i + 1),
        duration: 1.0,
        terminal,
    }
}

/// The chain with its error branch; with `direct`, skill a3 also jumps S -> B in 4 extra
/// episodes.
fn experiences(direct: bool) -> Vec<Experience> {
    let mut v = Vec::new();
    for k in 0..8 {
        v.push(exp(S, 0, A, -1.0, None, k, 0));
        if k % 4 == 3 {
            v.push(exp(A, 1, E, -1.0, None, k, 1));
            v.push(exp(E, 2, E, -3.0, None, k, 2));
            v.push(exp(E, 2, E, -3.0, None, k, 3));
            v.push(exp(E, 2, E, -3.0, Some(Terminal::Timeout), k, 4));
        } else {
            v.push(exp(A, 1, B, -1.0, None, k, 1));
            v.push(exp(B, 2, G, -0.1, Some(Terminal::Goal), k, 2));
        }
    }
    if direct {
        for k in 8..12 {
            v.push(exp(S, 3, B, -1.5, None, k, 0));
            v.push(exp(B, 2, G, -0.1, Some(Terminal::Goal), k, 2));
        }
    }
    v
}

struct Fixture {
    model: FunnelModel,
    graph: SuccessorGraph,
    s: usize,
    a: usize,
    b: usize,
    e: usize,
}

fn region_at(model: &FunnelModel, p: [f64; 2]) -> usize {
    let d = |i: usize| {
        let m = model.regions()[i].gaussian.mean();
        (m[0] - p[0]).hypot(m[1] - p[1])
    };
    let best = (0..model.regions().len())
        .min_by(|&i, &j| d(i).total_cmp(&d(j)))
        .expect("the model has regions");
    assert!(d(best) < 0.5, "no region at {p:?}");
    best
}

/// The trainer configuration with the successor threshold `h`.
fn trainer(h: f64) -> TrainerConfig {
    TrainerParams::default()
        .successor_threshold(h)
        .check()
        .unwrap()
}

fn fixture(direct: bool) -> Fixture {
    let config = FunnelParams::default().check().unwrap();
    let exps = experiences(direct);
    let (model, _) = FunnelModel::fit(&exps, &config).unwrap();
    let graph = SuccessorGraph::build(&model, &exps, &trainer(0.1)).unwrap();
    let (s, a, b, e) = (
        region_at(&model, S),
        region_at(&model, A),
        region_at(&model, B),
        region_at(&model, E),
    );
    assert_eq!(model.regions().len(), 4, "one region per input cluster");
    Fixture {
        model,
        graph,
        s,
        a,
        b,
        e,
    }
}

fn library(n: u32) -> SkillLibrary {
    common::library(&[A, B, G, B][..n as usize])
}

#[test]
fn successor_and_predecessor_sets_match_the_task_graph() {
    let f = fixture(false);
    let g = &f.graph;
    let succ = |i| g.successors(i).collect::<Vec<_>>();
    let sorted = |mut v: Vec<Node>| {
        v.sort();
        v
    };
    assert_eq!(succ(f.s), vec![Node::Region(f.a)]);
    assert_eq!(
        succ(f.a),
        sorted(vec![Node::Region(f.b), Node::Region(f.e)])
    );
    assert_eq!(succ(f.e), vec![Node::Region(f.e)]);
    let pred = |i| g.predecessors(i).collect::<Vec<_>>();
    assert_eq!(pred(f.a), vec![f.s]);
    assert_eq!(pred(f.b), vec![f.a]);
    let mut pe = vec![f.a, f.e];
    pe.sort();
    assert_eq!(pred(f.e), pe);
    assert!(pred(f.s).is_empty());
    // Hand count: 2 of the 8 transitions from A go to E.
    assert!((g.probability(f.a, Node::Region(f.e)) - 0.25).abs() < 1e-6);
    assert!((g.probability(f.a, Node::Region(f.b)) - 0.75).abs() < 1e-6);
}

#[test]
fn transitions_into_the_goal_go_to_the_goal_node() {
    let f = fixture(false);
    // B's only successor is the goal, although the goal state (30, 0) is nearest to B's
    // region: without the explicit goal node it would count as B -> B.
    assert_eq!(
        f.graph.successors(f.b).collect::<Vec<_>>(),
        vec![Node::Goal]
    );
    assert!((f.graph.probability(f.b, Node::Goal) - 1.0).abs() < 1e-6);
    assert!(f.graph.probability(f.b, Node::Region(f.b)) < 1e-6);
}

#[test]
fn the_threshold_h_decides_membership() {
    let exps = experiences(false);
    // With h = 0.3 the 25% branch into E is no longer a successor of A.
    let config = FunnelParams::default().check().unwrap();
    let (model, _) = FunnelModel::fit(&exps, &config).unwrap();
    let h = trainer(0.3);
    let g = SuccessorGraph::build(&model, &exps, &h).unwrap();
    let (a, b) = (region_at(&model, A), region_at(&model, B));
    assert_eq!(g.successors(a).collect::<Vec<_>>(), vec![Node::Region(b)]);
}

#[test]
fn far_away_states_do_not_underflow() {
    // Every density of a state 1 km away underflows to 0 in f64; in log space the region
    // weights are still well defined and the probabilities stay finite and normalised.
    let mut exps = experiences(false);
    let mut far = exp(S, 0, A, -1.0, None, 0, 0);
    far.z.pose = vec![1.0e5, -1.0e5];
    exps.push(far);
    let config = FunnelParams::default().novelty(false).check().unwrap();
    let (model, _) = FunnelModel::fit(&exps[..exps.len() - 1], &config).unwrap();
    let g = SuccessorGraph::build(&model, &exps, &trainer(0.1)).unwrap();
    for i in 0..g.regions() {
        let total: f64 = (0..g.regions())
            .map(|j| g.probability(i, Node::Region(j)))
            .sum::<f64>()
            + g.probability(i, Node::Goal);
        assert!((total - 1.0).abs() < 1e-9, "row {i} sums to {total}");
    }
}

#[test]
fn candidates_are_predecessors_and_successors_successors() {
    let f = fixture(false);
    let lib = library(3);
    // From E: backtrack to A (its predecessor); E itself is never a candidate.
    let r = candidates(&f.model, &f.graph, &lib, f.e);
    let all: Vec<_> = r
        .kept
        .iter()
        .chain(r.rejected.iter().map(|(c, _)| c))
        .map(|c| (c.region, c.rule))
        .collect();
    assert_eq!(all, vec![(f.a, RecoveryRule::Backtrack)]);
    // From S: skip to A's successors B and E.
    let r = candidates(&f.model, &f.graph, &lib, f.s);
    let mut all: Vec<_> = r
        .kept
        .iter()
        .chain(r.rejected.iter().map(|(c, _)| c))
        .map(|c| (c.region, c.rule))
        .collect();
    all.sort_by_key(|c| c.0);
    let mut want = vec![(f.b, RecoveryRule::Skip), (f.e, RecoveryRule::Skip)];
    want.sort_by_key(|c| c.0);
    assert_eq!(all, want);
}

#[test]
fn value_filter_keeps_the_repair_and_drops_worse_targets() {
    let f = fixture(false);
    let lib = library(3);
    // From the dead end E, A is much better: the backtrack is kept and proposed, aimed at
    // A's mean.
    let (p, r) = propose(&f.model, &f.graph, &lib, f.e);
    let p = p.expect("a backtrack from the dead end");
    assert_eq!(
        (p.from_region, p.to_region, p.rule),
        (f.e, f.a, RecoveryRule::Backtrack)
    );
    let mean = f.model.regions()[f.a].gaussian.mean();
    assert_eq!(p.goal, mean[..2].to_vec());
    assert_eq!(r.best().map(|c| c.region), Some(f.a));
    // From S, the skip to B is kept, the skip into the dead end E is dropped for its value.
    let r = candidates(&f.model, &f.graph, &lib, f.s);
    assert_eq!(
        r.kept.iter().map(|c| c.region).collect::<Vec<_>>(),
        vec![f.b]
    );
    assert!(matches!(
        r.rejected.as_slice(),
        [(c, Rejection::NotValuable { .. })] if c.region == f.e
    ));
    // From B, backtracking to the worse A is dropped.
    let r = candidates(&f.model, &f.graph, &lib, f.b);
    assert!(r.kept.is_empty());
    assert!(matches!(
        r.rejected.as_slice(),
        [(c, Rejection::NotValuable { current, candidate })]
            if c.region == f.a && current > candidate
    ));
}

#[test]
fn candidates_reachable_by_an_existing_skill_are_dropped() {
    // Skill a3 already jumps S -> B: the skip S -> B is not generated again.
    let f = fixture(true);
    let lib = library(4);
    let r = candidates(&f.model, &f.graph, &lib, f.s);
    assert!(
        r.rejected
            .iter()
            .any(|(c, why)| c.region == f.b && *why == Rejection::Reachable { skill: SkillId(3) }),
        "{r:?}"
    );
    assert!(r.kept.iter().all(|c| c.region != f.b));
}

#[test]
fn candidates_already_generated_are_dropped() {
    let f = fixture(false);
    let mut lib = library(3);
    let id = lib.add_recovery(A.to_vec(), None, f.e, f.a, RecoveryRule::Backtrack, 0);
    let (p, r) = propose(&f.model, &f.graph, &lib, f.e);
    assert_eq!(p, None, "nothing left: fall back to the policy");
    assert_eq!(
        r.rejected
            .iter()
            .map(|(c, why)| (c.region, *why))
            .collect::<Vec<_>>(),
        vec![(f.a, Rejection::AlreadyGenerated { skill: id })]
    );
}

#[test]
fn candidates_without_a_funnel_have_no_value_and_are_dropped() {
    // A region X at (20, 16) that states reach (from B) but no skill starts from: the model
    // has no funnel there, so it has no value. (Made by adding X to a saved model.)
    let f = fixture(false);
    let text = f.model.to_ron().unwrap();
    let x = "        Region(\n            gaussian: GaussianData(\n                mean: [20.0, 16.0, 1.0],\n                cov: [0.2, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.01],\n            ),\n            origin: Clustered(samples: 4),\n        ),\n    ],\n    funnels: [";
    assert!(text.contains("    ],\n    funnels: ["));
    let model = FunnelModel::from_ron(&text.replacen("    ],\n    funnels: [", x, 1)).unwrap();
    let xr = region_at(&model, [20.0, 16.0]);
    assert_eq!(model.region_value(xr), None);
    let mut exps = experiences(false);
    for k in 0..4 {
        exps.push(exp(B, 2, [20.0, 16.0], -1.0, None, k, 5));
    }
    let graph = SuccessorGraph::build(&model, &exps, &trainer(0.1)).unwrap();
    assert!(graph.is_successor(f.b, Node::Region(xr)));
    let r = candidates(&model, &graph, &library(3), f.a);
    assert!(
        r.rejected
            .iter()
            .any(|(c, why)| c.region == xr && c.value.is_none() && *why == Rejection::NoValue),
        "{r:?}"
    );
}
