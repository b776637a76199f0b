//! The successor/predecessor relation between regions (Sec. IV-B).
//!
//! Region `j` is a *successor* of region `i` when
//! `sum_t phi_j(z'_t) phi_i(z_t) / sum_t sum_k phi_k(z'_t) phi_i(z_t) > h`,
//! the probability of moving from `i` to `j`, marginalised over skills; `i` is then a
//! *predecessor* of `j`. Everything is computed in log space with an online log-sum-exp, so
//! states far from every region (densities that underflow to 0 in `f64`) still count.
//!
//! The goal has no region: goal states are never skill inputs (docs/DECISIONS.md, section 7). An
//! experience that ended in the goal ([`Terminal::Goal`]) therefore sends its whole weight to
//! a separate [`Node::Goal`] instead of to whichever region happens to be nearest to the goal
//! state; the goal is a successor like any region, but never a recovery target.

use funnel_core::{Experience, FunnelError, FunnelModel, SkillId, Terminal};
use serde::{Deserialize, Serialize};

use crate::TrainerConfig;

/// A node of the successor graph: a region of the model, or the goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Node {
    /// Region index of the model.
    Region(usize),
    /// The goal region `G` of the task (no input region of its own).
    Goal,
}

/// Online weighted average of destination distributions, in log space.
#[derive(Clone, Debug)]
struct Acc {
    /// Largest log-weight seen.
    max: f64,
    /// `sum_t exp(l_t - max)`.
    den: f64,
    /// `sum_t exp(l_t - max) d_tj`, one entry per region plus the goal (last).
    num: Vec<f64>,
}

impl Acc {
    fn new(nodes: usize) -> Self {
        Self {
            max: f64::NEG_INFINITY,
            den: 0.0,
            num: vec![0.0; nodes],
        }
    }

    fn add(&mut self, log_w: f64, dest: &[(usize, f64)]) {
        if log_w == f64::NEG_INFINITY || log_w.is_nan() {
            return;
        }
        if log_w > self.max {
            let scale = (self.max - log_w).exp();
            self.den *= scale;
            for v in &mut self.num {
                *v *= scale;
            }
            self.max = log_w;
        }
        let w = (log_w - self.max).exp();
        self.den += w;
        for &(j, d) in dest {
            self.num[j] += w * d;
        }
    }

    fn into_probabilities(mut self) -> Vec<f64> {
        if self.den > 0.0 {
            for v in &mut self.num {
                *v /= self.den;
            }
        }
        self.num
    }
}

fn log_sum_exp(v: &[f64]) -> f64 {
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return max;
    }
    max + v.iter().map(|&x| (x - max).exp()).sum::<f64>().ln()
}

/// The successor relation between the regions of a model, from all experiences so far.
///
/// Also keeps the same probabilities per funnel (region, skill), which is what "the robot
/// already has a skill for transitioning from the current funnel to the candidate" means in
/// the heuristic: skill `a` moves from `i` to `j` when `P(j | i, a) > h`.
#[derive(Clone, Debug, PartialEq)]
pub struct SuccessorGraph {
    regions: usize,
    threshold: f64,
    /// Row-major `regions x (regions + 1)`; the last column is the goal.
    prob: Vec<f64>,
    /// Per funnel (region, skill), sorted: `P(node | region, skill)` over regions + goal.
    per_skill: Vec<((usize, SkillId), Vec<f64>)>,
    /// Per region: the skill whose experiences most often ended there.
    entering: Vec<Option<SkillId>>,
}

/// `ln phi_i(z)` for every region `i` of `model`, into `out` (`feat` is scratch).
fn log_densities(
    model: &FunnelModel,
    z: &funnel_core::AugmentedState,
    feat: &mut Vec<f64>,
    out: &mut Vec<f64>,
) -> Result<(), FunnelError> {
    model.features_into(z, feat)?;
    out.clear();
    out.extend(model.regions().iter().map(|r| r.gaussian.log_pdf(feat)));
    Ok(())
}

/// The regions a non-goal experience ended in, from its next state's log densities `b`
/// (log-sum-exp `lse_b`): each region with its normalised density above 1e-12, pushed onto
/// `dest`. Returns the most likely region (the first of equals; 0 without regions).
fn region_destinations(b: &[f64], lse_b: f64, dest: &mut Vec<(usize, f64)>) -> usize {
    let mut best = 0;
    for (j, &l) in b.iter().enumerate() {
        let d = (l - lse_b).exp();
        if d > 1e-12 {
            dest.push((j, d));
        }
        if l > b[best] {
            best = j;
        }
    }
    best
}

/// What [`SuccessorGraph::build`] sums over the experiences, before it becomes
/// probabilities.
struct Sums {
    /// Per region: the weighted destinations over the nodes (regions + goal).
    rows: Vec<Acc>,
    /// The model's funnels (region, skill), sorted, without repeats.
    funnel_keys: Vec<(usize, SkillId)>,
    /// Per funnel key: the weighted destinations over the nodes.
    per_skill: Vec<Acc>,
    /// Per region: how many experiences of each skill ended most likely there.
    entering_counts: Vec<Vec<(SkillId, usize)>>,
}

impl Sums {
    /// Empty sums over `nodes` nodes for the regions and funnels of `model`.
    fn new(model: &FunnelModel, nodes: usize) -> Self {
        let nr = model.regions().len();
        let mut funnel_keys: Vec<(usize, SkillId)> = model
            .funnels()
            .iter()
            .map(|f| (f.region, f.skill))
            .collect();
        funnel_keys.sort_unstable();
        funnel_keys.dedup();
        Self {
            rows: (0..nr).map(|_| Acc::new(nodes)).collect(),
            per_skill: (0..funnel_keys.len()).map(|_| Acc::new(nodes)).collect(),
            funnel_keys,
            entering_counts: vec![Vec::new(); nr],
        }
    }

    /// Counts an experience of `skill` that ended most likely in `region`.
    fn count_entering(&mut self, region: usize, skill: SkillId) {
        let counts = &mut self.entering_counts[region];
        match counts.iter_mut().find(|(s, _)| *s == skill) {
            Some((_, c)) => *c += 1,
            None => counts.push((skill, 1)),
        }
    }

    /// Adds an experience of `skill` that started with region log densities `a` and went to
    /// `dest`, weighted from region `i` by `source(a[i])`: to every region's row and to the
    /// funnels of `skill`.
    fn add(
        &mut self,
        skill: SkillId,
        a: &[f64],
        source: impl Fn(f64) -> f64,
        dest: &[(usize, f64)],
    ) {
        for (i, row) in self.rows.iter_mut().enumerate() {
            row.add(source(a[i]), dest);
        }
        // Funnels of this skill (keys sorted by region, then skill).
        for (k, &(r, s)) in self.funnel_keys.iter().enumerate() {
            if s == skill {
                self.per_skill[k].add(source(a[r]), dest);
            }
        }
    }

    /// The graph these sums give, with successor threshold `threshold`.
    fn into_graph(self, threshold: f64) -> SuccessorGraph {
        let regions = self.rows.len();
        let mut prob = Vec::with_capacity(regions * (regions + 1));
        for row in self.rows {
            prob.extend(row.into_probabilities());
        }
        let per_skill = self
            .funnel_keys
            .into_iter()
            .zip(self.per_skill.into_iter().map(Acc::into_probabilities))
            .collect();
        let entering = self
            .entering_counts
            .into_iter()
            .map(|c| {
                c.into_iter()
                    .max_by(|x, y| x.1.cmp(&y.1).then(y.0.cmp(&x.0)))
                    .map(|(s, _)| s)
            })
            .collect();
        SuccessorGraph {
            regions,
            threshold,
            prob,
            per_skill,
            entering,
        }
    }
}

impl SuccessorGraph {
    /// Computes the relation over `experiences` (the whole log) for the regions of `model`,
    /// with `config`'s threshold `h` (`successor_threshold`). Each experience counts with its
    /// normalised region weights: `z_t` belongs to region `i` with weight
    /// `phi_i(z_t) / sum_k phi_k(z_t)`, and `z'_t` to region `j` with
    /// `phi_j(z'_t) / sum_k phi_k(z'_t)` (or wholly to the goal), so `P(j | i)` is the
    /// empirical next-region distribution (the paper weighs by the raw densities,
    /// docs/DECISIONS.md section 8).
    ///
    /// # Errors
    /// If an experience holds a non-finite value.
    ///
    /// # Panics
    /// If an experience does not have the model's layout (a caller bug).
    pub fn build(
        model: &FunnelModel,
        experiences: &[Experience],
        config: &TrainerConfig,
    ) -> Result<Self, FunnelError> {
        let nr = model.regions().len();
        let goal = nr;
        let mut sums = Sums::new(model, nr + 1);
        let mut a = Vec::with_capacity(nr);
        let mut b = Vec::with_capacity(nr);
        let mut feat = Vec::new();
        let mut dest: Vec<(usize, f64)> = Vec::with_capacity(nr + 1);
        for e in experiences {
            log_densities(model, &e.z, &mut feat, &mut a)?;
            let lse_a = log_sum_exp(&a);
            log_densities(model, &e.z_next, &mut feat, &mut b)?;
            // ln sum_k phi_k(z'_t).
            let log_mass = log_sum_exp(&b);
            dest.clear();
            if e.terminal == Some(Terminal::Goal) {
                dest.push((goal, 1.0));
            } else {
                let best = region_destinations(&b, log_mass, &mut dest);
                if nr > 0 {
                    sums.count_entering(best, e.skill);
                }
            }
            sums.add(e.skill, &a, |l: f64| l - lse_a, &dest);
        }
        Ok(sums.into_graph(config.successor_threshold))
    }

    /// Number of regions (nodes other than the goal).
    pub fn regions(&self) -> usize {
        self.regions
    }

    /// The threshold `h`.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    fn column(&self, node: Node) -> usize {
        match node {
            Node::Region(j) => {
                assert!(j < self.regions, "region {j} of {}", self.regions);
                j
            }
            Node::Goal => self.regions,
        }
    }

    /// `P(node | region)`, marginalised over skills (0 for a region without data).
    ///
    /// # Panics
    /// If a region index is out of range.
    #[track_caller]
    pub fn probability(&self, from: usize, to: Node) -> f64 {
        assert!(from < self.regions, "region {from} of {}", self.regions);
        self.prob[from * (self.regions + 1) + self.column(to)]
    }

    /// Whether `to` is a successor of region `from` (`P(to | from) > h`).
    #[track_caller]
    pub fn is_successor(&self, from: usize, to: Node) -> bool {
        self.probability(from, to) > self.threshold
    }

    /// The successors of region `from`, regions ascending then the goal.
    #[track_caller]
    pub fn successors(&self, from: usize) -> impl Iterator<Item = Node> + '_ {
        (0..self.regions)
            .map(Node::Region)
            .chain(std::iter::once(Node::Goal))
            .filter(move |&n| self.is_successor(from, n))
    }

    /// The predecessors of region `to`: regions `i` with `to` among their successors.
    #[track_caller]
    pub fn predecessors(&self, to: usize) -> impl Iterator<Item = usize> + '_ {
        assert!(to < self.regions, "region {to} of {}", self.regions);
        (0..self.regions).filter(move |&i| self.is_successor(i, Node::Region(to)))
    }

    /// `P(node | region, skill)` for a funnel of the model; `None` where the model has no
    /// funnel (region, skill).
    pub fn skill_probability(&self, from: usize, skill: SkillId, to: Node) -> Option<f64> {
        let col = self.column(to);
        self.per_skill
            .binary_search_by(|(k, _)| k.cmp(&(from, skill)))
            .ok()
            .map(|i| self.per_skill[i].1[col])
    }

    /// The skills with a funnel in `from` whose experiences moved to `to` with probability
    /// above `h`, ascending.
    pub fn skills_reaching(&self, from: usize, to: Node) -> impl Iterator<Item = SkillId> + '_ {
        let col = self.column(to);
        let start = self.per_skill.partition_point(|((r, _), _)| *r < from);
        self.per_skill[start..]
            .iter()
            .take_while(move |((r, _), _)| *r == from)
            .filter(move |(_, p)| p[col] > self.threshold)
            .map(|((_, s), _)| *s)
    }

    /// The skill whose experiences most often ended in `region` (ties: lowest id), if any.
    pub fn entering_skill(&self, region: usize) -> Option<SkillId> {
        self.entering.get(region).copied().flatten()
    }
}
