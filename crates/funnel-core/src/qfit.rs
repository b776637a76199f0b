//! Fitting the funnel values `q_i` (Sec. IV-A) over precomputed sparse weights.

use std::collections::HashMap;

use crate::model::argmax;
use crate::{FunnelError, GreedyPrior, QUpdate};

/// Sparse experience x funnel weights, precomputed once per model update.
///
/// For experience `t`: the normalised weights `phi_i(z_t) / sum_j phi_j(z_t)` over the funnels
/// of its skill (`input`), and for its next state one group per selectable skill `a'` with the
/// weights over that skill's funnels, so that `Q_t = r_t + gamma max_{a'} sum_i w_i q_i` costs
/// a few multiply-adds.
///
/// The target side is stored once per *target class*: experiences with the same reward,
/// the same bootstrap flag and the same next-state groups (each group stored once per
/// distinct list of (funnel, weight)) have the same target. Many experiences share one (a
/// next state deep inside a region has weight 1 on its funnel), and a sweep computes each
/// class's target once instead of once per experience, with the same arithmetic.
#[derive(Clone, Debug, Default)]
pub struct WeightMatrix {
    pub(crate) in_start: Vec<usize>,
    pub(crate) in_idx: Vec<u32>,
    pub(crate) in_w: Vec<f64>,
    /// Per experience its reward, and its target class.
    pub(crate) reward: Vec<f64>,
    class: Vec<u32>,
    /// Distinct groups: group `g` is `grp_idx`/`grp_w[grp_start[g]..grp_start[g + 1]]`.
    grp_start: Vec<usize>,
    grp_idx: Vec<u32>,
    grp_w: Vec<f64>,
    /// Target classes: reward, bootstrap flag, and the groups
    /// `cls_groups[cls_start[c]..cls_start[c + 1]]`.
    cls_reward: Vec<f64>,
    cls_bootstrap: Vec<bool>,
    cls_start: Vec<usize>,
    cls_groups: Vec<u32>,
    /// Next-state weights pushed, repeats included.
    next_weights: usize,
    /// While building: ids of the distinct groups and classes by content, the key being
    /// looked up, and the groups of the experience being pushed.
    group_ids: HashMap<Vec<u64>, u32>,
    class_ids: HashMap<Vec<u64>, u32>,
    key: Vec<u64>,
    groups: Vec<u32>,
}

impl WeightMatrix {
    /// An empty matrix, ready for [`WeightMatrix::push_input`] etc.
    pub(crate) fn new() -> Self {
        Self {
            in_start: vec![0],
            grp_start: vec![0],
            cls_start: vec![0],
            ..Self::default()
        }
    }

    pub(crate) fn push_input(&mut self, weights: &[(u32, f64)]) {
        for &(i, w) in weights {
            self.in_idx.push(i);
            self.in_w.push(w);
        }
        self.in_start.push(self.in_idx.len());
    }

    pub(crate) fn push_next_group(&mut self, weights: &[(u32, f64)]) {
        self.key.clear();
        for &(i, w) in weights {
            self.key.extend([u64::from(i), w.to_bits()]);
        }
        let id = match self.group_ids.get(self.key.as_slice()) {
            Some(&id) => id,
            None => {
                let id = (self.grp_start.len() - 1) as u32;
                for &(i, w) in weights {
                    self.grp_idx.push(i);
                    self.grp_w.push(w);
                }
                self.grp_start.push(self.grp_idx.len());
                self.group_ids.insert(self.key.clone(), id);
                id
            }
        };
        self.groups.push(id);
        self.next_weights += weights.len();
    }

    pub(crate) fn finish_experience(&mut self, reward: f64, bootstrap: bool) {
        self.key.clear();
        self.key.extend([reward.to_bits(), u64::from(bootstrap)]);
        self.key.extend(self.groups.iter().map(|&g| u64::from(g)));
        let id = match self.class_ids.get(self.key.as_slice()) {
            Some(&id) => id,
            None => {
                let id = self.cls_reward.len() as u32;
                self.cls_reward.push(reward);
                self.cls_bootstrap.push(bootstrap);
                self.cls_groups.extend_from_slice(&self.groups);
                self.cls_start.push(self.cls_groups.len());
                self.class_ids.insert(self.key.clone(), id);
                id
            }
        };
        self.groups.clear();
        self.class.push(id);
        self.reward.push(reward);
    }

    /// Number of experiences.
    pub fn len(&self) -> usize {
        self.reward.len()
    }

    /// Whether there are no experiences.
    pub fn is_empty(&self) -> bool {
        self.reward.is_empty()
    }

    /// Number of stored non-zero weights (input and next-state, the latter counted once per
    /// experience).
    pub fn nnz(&self) -> usize {
        self.in_w.len() + self.next_weights
    }

    #[inline]
    fn inputs(&self, t: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = self.in_start[t]..self.in_start[t + 1];
        self.in_idx[r.clone()]
            .iter()
            .zip(&self.in_w[r])
            .map(|(&i, &w)| (i as usize, w))
    }

    #[inline]
    fn q_input(&self, t: usize, q: &[f64]) -> f64 {
        self.q_input_by(t, |i| q[i])
    }

    /// [`WeightMatrix::q_input`] with funnel `i` valued `value(i)`.
    #[inline]
    fn q_input_by(&self, t: usize, value: impl Fn(usize) -> f64) -> f64 {
        let r = self.in_start[t]..self.in_start[t + 1];
        self.in_idx[r.clone()]
            .iter()
            .zip(&self.in_w[r])
            .map(|(&i, w)| w * value(i as usize))
            .sum()
    }

    /// The groups of class `c`.
    #[inline]
    fn groups_of(&self, c: usize) -> &[u32] {
        &self.cls_groups[self.cls_start[c]..self.cls_start[c + 1]]
    }

    /// The funnels and weights of group `g`.
    #[inline]
    fn group(&self, g: u32) -> (&[u32], &[f64]) {
        let r = self.grp_start[g as usize]..self.grp_start[g as usize + 1];
        (&self.grp_idx[r.clone()], &self.grp_w[r])
    }

    /// The value `sum_i w_i value(i)` of group `g`.
    #[inline]
    fn group_value(&self, g: u32, value: impl Fn(usize) -> f64) -> f64 {
        let (idx, wts) = self.group(g);
        idx.iter()
            .zip(wts)
            .map(|(&i, w)| w * value(i as usize))
            .sum()
    }

    /// The best group of class `c` under `q` and its value (ties: the first), `None` if it
    /// has no groups.
    fn best_group(&self, c: usize, q: &[f64]) -> Option<(f64, u32)> {
        self.best_group_by(c, |i| q[i])
    }

    /// [`WeightMatrix::best_group`] with funnel `i` valued `value(i)`.
    fn best_group_by(&self, c: usize, value: impl Fn(usize) -> f64 + Copy) -> Option<(f64, u32)> {
        let mut best: Option<(f64, u32)> = None;
        for &g in self.groups_of(c) {
            let v = self.group_value(g, value);
            if best.is_none_or(|(b, _)| v > b) {
                best = Some((v, g));
            }
        }
        best
    }

    /// `max_{a'} Q(z', a')` over the groups of class `c`, or 0 if there are none.
    fn v_next(&self, c: usize, q: &[f64]) -> f64 {
        self.v_next_by(c, |i| q[i])
    }

    /// [`WeightMatrix::v_next`] with funnel `i` valued `value(i)`.
    fn v_next_by(&self, c: usize, value: impl Fn(usize) -> f64 + Copy) -> f64 {
        self.best_group_by(c, value)
            .map(|(v, _)| v)
            .filter(|v| v.is_finite())
            .unwrap_or(0.0)
    }

    /// The most weighted funnel of experience `t`'s start state (`None` without inputs).
    fn top_input(&self, t: usize) -> Option<u32> {
        let r = self.in_start[t]..self.in_start[t + 1];
        top_of(&self.in_idx[r.clone()], &self.in_w[r])
    }

    /// The most weighted funnel of the best group of class `c` under `q` (the greedy skill's
    /// at the next state), `None` if it has no groups.
    fn greedy_top_funnel(&self, c: usize, q: &[f64]) -> Option<u32> {
        let (idx, wts) = self.group(self.best_group(c, q)?.1);
        top_of(idx, wts)
    }

    /// The target `r + gamma max_{a'} Q(z', a')` of class `c` (`r` alone without bootstrap).
    fn class_target(&self, c: usize, q: &[f64], gamma: f64) -> f64 {
        self.class_target_by(c, |i| q[i], gamma)
    }

    /// [`WeightMatrix::class_target`] with funnel `i` valued `value(i)`.
    fn class_target_by(&self, c: usize, value: impl Fn(usize) -> f64 + Copy, gamma: f64) -> f64 {
        self.cls_reward[c]
            + if self.cls_bootstrap[c] {
                gamma * self.v_next_by(c, value)
            } else {
                0.0
            }
    }
}

/// The funnel with the largest weight (ties: the first), `None` if there are none.
fn top_of(idx: &[u32], w: &[f64]) -> Option<u32> {
    (!idx.is_empty()).then(|| idx[argmax(w)])
}

/// Pseudo-experiences added to every funnel's average by [`QUpdate::TargetAverage`]:
/// `count` of them, each with target `value`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prior {
    /// Number of pseudo-experiences (a weight, like the experiences' own).
    pub count: f64,
    /// Their target.
    pub value: f64,
}

/// How Q fitting ended.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QFitReport {
    /// Sweeps over all experiences performed.
    pub sweeps: usize,
    /// Whether the largest change fell below the tolerance.
    pub converged: bool,
    /// Largest change of any `q_i` in the last sweep.
    pub max_change: f64,
}

/// The paper's rule, one experience at a time in order (`q` changes as it goes).
fn per_sample_sweep(w: &WeightMatrix, q: &mut [f64], gamma: f64, alpha: f64) {
    for t in 0..w.len() {
        let target = w.class_target(w.class[t] as usize, q, gamma);
        let delta = alpha * (target - w.q_input(t, q));
        let r = w.in_start[t]..w.in_start[t + 1];
        for (&i, wt) in w.in_idx[r.clone()].iter().zip(&w.in_w[r]) {
            q[i as usize] += delta * wt;
        }
    }
}

/// Per funnel, the input-weighted mean of the discounted returns its experiences realised:
/// `G_t = r_t + gamma G_{t+1}` while the episode goes on (`continues[t]`: experience `t + 1`
/// starts where `t` ended), and the fitted target `r_t + gamma max Q(z', .)` under `q` (`r_t`
/// at the goal) where it ended or was cut off. A funnel without input weight gets its `q`.
pub(crate) fn realised_returns(
    w: &WeightMatrix,
    q: &[f64],
    gamma: f64,
    continues: &[bool],
) -> Vec<f64> {
    let mut out = vec![0.0; q.len()];
    let mut scratch = ReturnsScratch::default();
    let ends = Ends {
        follow: continues,
        fails: &[],
        floor: 0.0,
        retries: None,
    };
    realised_returns_into(w, (q, &[]), gamma, ends, &mut scratch, &mut out);
    out
}

/// Where the returns of [`realised_returns_into`] go on and how they end: experience `t`'s
/// return goes on into `t + 1` where `follow[t]`; otherwise it bootstraps from the fitted
/// target, or, where `fails[t]` (missing entries are false), from `floor`. With `retries`,
/// a bootstrap values the funnels its episode executed so far by their retry values, and the
/// experiences that retried a funnel are averaged apart.
#[derive(Clone, Copy)]
pub(crate) struct Ends<'a> {
    pub(crate) follow: &'a [bool],
    pub(crate) fails: &'a [bool],
    pub(crate) floor: f64,
    pub(crate) retries: Option<&'a Retries>,
}

/// Buffers of [`realised_returns_into`]: per experience its return, per funnel the sums
/// (those of the retries apart, with [`Ends::retries`]).
#[derive(Default)]
pub(crate) struct ReturnsScratch {
    g: Vec<f64>,
    num: Vec<f64>,
    den: Vec<f64>,
    num_re: Vec<f64>,
    den_re: Vec<f64>,
}

/// The record's retries (`FunnelParams::greedy_retry_values`): per experience the funnel
/// it executed (its most weighted input), the first experience of its episode, and which
/// try of that funnel in the episode it was (0 for the first, at most `levels`).
pub(crate) struct Retries {
    top: Vec<Option<u32>>,
    start: Vec<usize>,
    level: Vec<usize>,
    levels: usize,
    funnels: usize,
}

impl Retries {
    /// The tries of the episodes that `continues` delimits (experience `t + 1` goes on from
    /// `t` where `continues[t]`), counted up to `levels`, over `funnels` funnels.
    pub(crate) fn new(w: &WeightMatrix, continues: &[bool], levels: usize, funnels: usize) -> Self {
        let n = w.len();
        let top: Vec<Option<u32>> = (0..n).map(|t| w.top_input(t)).collect();
        let mut start = Vec::with_capacity(n);
        let mut level = Vec::with_capacity(n);
        let mut first = 0;
        for t in 0..n {
            if t > 0 && !continues[t - 1] {
                first = t;
            }
            start.push(first);
            let before = match top[t] {
                Some(_) => top[first..t].iter().filter(|&&f| f == top[t]).count(),
                None => 0,
            };
            level.push(before.min(levels));
        }
        Self {
            top,
            start,
            level,
            levels,
            funnels,
        }
    }

    /// The retry level of funnel `f` after experience `t`: how often its episode executed it
    /// up to and including `t`, at most `levels`.
    fn tries(&self, t: usize, f: u32) -> usize {
        let done = self.top[self.start[t]..=t]
            .iter()
            .filter(|&&g| g == Some(f));
        done.count().min(self.levels)
    }

    /// Funnel `f`'s value after experience `t`: its first-try value in `v`, or the retry
    /// value of its level in `v_re` (level `k` at `(k - 1) * funnels + f`).
    fn value(&self, t: usize, f: usize, (v, v_re): (&[f64], &[f64])) -> f64 {
        match self.tries(t, f as u32) {
            0 => v[f],
            k => v_re[(k - 1) * self.funnels + f],
        }
    }

    /// `max_{a'}` over the groups at experience `t`'s next state, the funnels valued as
    /// [`Retries::value`] says; 0 if there are none or the best is not finite.
    fn v_next(&self, w: &WeightMatrix, t: usize, vals: (&[f64], &[f64])) -> f64 {
        w.v_next_by(w.class[t] as usize, |i| self.value(t, i, vals))
    }

    /// Experience `t`'s target `r + gamma max_{a'} Q(z', a')` after its episode so far.
    fn target(&self, w: &WeightMatrix, t: usize, vals: (&[f64], &[f64]), gamma: f64) -> f64 {
        w.class_target_by(w.class[t] as usize, |i| self.value(t, i, vals), gamma)
    }

    /// The value of experience `t + 1`'s skill at its start, after experience `t`.
    fn next_input_value(&self, w: &WeightMatrix, t: usize, vals: (&[f64], &[f64])) -> f64 {
        w.q_input_by(t + 1, |i| self.value(t, i, vals))
    }
}

/// [`realised_returns`] into `out` (one entry per funnel), with the episodes' ends given by
/// `ends`, reusing `scratch`. `q` is `(v, v_re)`: the values, and the retry values that
/// [`Ends::retries`] reads (empty without; level by level). With retries, `out` averages
/// the first tries and the scratch's `num_re`/`den_re` sum the retries, level by level.
pub(crate) fn realised_returns_into(
    w: &WeightMatrix,
    q: (&[f64], &[f64]),
    gamma: f64,
    ends: Ends<'_>,
    scratch: &mut ReturnsScratch,
    out: &mut [f64],
) {
    let ReturnsScratch {
        g,
        num,
        den,
        num_re,
        den_re,
    } = scratch;
    g.clear();
    g.resize(w.len(), 0.0);
    let mut next = 0.0;
    for t in (0..w.len()).rev() {
        g[t] = if ends.follow[t] {
            w.reward[t] + gamma * next
        } else if ends.fails.get(t) == Some(&true) {
            w.reward[t] + gamma * ends.floor
        } else if let Some(r) = ends.retries {
            r.target(w, t, q, gamma)
        } else {
            w.class_target(w.class[t] as usize, q.0, gamma)
        };
        next = g[t];
    }
    let nf = q.0.len();
    for buf in [&mut *num, &mut *den] {
        buf.clear();
        buf.resize(nf, 0.0);
    }
    if let Some(r) = ends.retries {
        for buf in [&mut *num_re, &mut *den_re] {
            buf.clear();
            buf.resize(r.levels * nf, 0.0);
        }
    }
    for (t, gt) in g.iter().enumerate() {
        let level = ends.retries.map_or(0, |r| r.level[t]);
        let (n, d, at) = match level {
            0 => (&mut *num, &mut *den, 0),
            k => (&mut *num_re, &mut *den_re, (k - 1) * nf),
        };
        for (i, wt) in w.inputs(t) {
            n[at + i] += wt * gt;
            d[at + i] += wt;
        }
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = if den[i] > 0.0 {
            num[i] / den[i]
        } else {
            q.0[i]
        };
    }
}

/// Per funnel, the input-weighted standard deviation of the returns the last
/// [`realised_returns_into`] on `scratch` computed, around their means `mean` (its output),
/// into `out`; 0 for a funnel without input weight.
fn returns_spread_into(w: &WeightMatrix, scratch: &ReturnsScratch, mean: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    for (t, gt) in scratch.g.iter().enumerate() {
        for (i, wt) in w.inputs(t) {
            out[i] += wt * gt * gt;
        }
    }
    for ((o, m), den) in out.iter_mut().zip(mean).zip(&scratch.den) {
        *o = if *den > 0.0 {
            (*o / den - m * m).max(0.0).sqrt()
        } else {
            0.0
        };
    }
}

/// The fixed point of `v_i = (W_i g_i(v) + c u) / (W_i + c)`: each funnel's realised return
/// `g_i` (as in [`realised_returns`], its episodes' cut-off ends bootstrapped from `v`
/// itself), shrunk once by the prior (`c` pseudo-experiences of value `u`). Starts from `q`,
/// iterates until no value moves by `tolerance` or `max_sweeps` is reached. `rule` is one of
/// the three rules from realised returns (another is read as `Returns`).
///
/// With `GreedyReturns` and `RepeatsFail`, an episode's return is also cut where its next
/// skill was not the greedy one under `v` (its value at that state below the best selectable
/// value there) and bootstraps from that best value: the values are then those of the greedy
/// policy, which follows a recorded episode only while the episode did what it would do. The
/// cuts start from the uncut fixed point; after each fixed point the steps that leave its
/// greedy policy are cut, and a cut step stays cut, so the cuts settle (the greedy choice of
/// a skill that leaves the robot where it was could otherwise alternate from one round to
/// the next). With `RepeatsFail`, a return that ends by bootstrapping into its own funnel
/// again (see [`mark_repeats_in_place`]) bootstraps from `u` instead, marked in the same
/// rounds and as sticky.
///
/// With a `spread_penalty` `kappa` above 0, each value is also lowered by `kappa sd_i /
/// sqrt(W_i + c)`, `sd_i` the input-weighted spread of the funnel's returns in that sweep: a
/// lower confidence bound, inside the fixed point (so bootstraps and cuts see it too).
///
/// `timed_out` (empty, or one flag per experience) marks the experiences whose returns end
/// at the floor `u` instead of bootstrapping: a time limit counted as a failure.
///
/// With `retries` levels above 0 (`FunnelParams::greedy_retry_values`; no spread penalty),
/// the experiences that executed a funnel for the `k`-th time in their episode (`k` from 2)
/// are left out of its value and form its retry value of level `min(k - 1, retries)`
/// instead, `v_k,i = (W_k,i g_k,i + c v_k-1,i) / (W_k,i + c)` (shrunk towards the level
/// below, so a level the record never reached keeps it), and every bootstrap and cut values
/// each funnel by the tries its episode made so far. Returns the values and, with retries,
/// the retry values, level by level (`(k - 1) * funnels + i`).
pub(crate) fn shrunk_returns(
    w: &WeightMatrix,
    q: &[f64],
    (gamma, tolerance, max_sweeps): (f64, f64, usize),
    (continues, timed_out): (&[bool], &[bool]),
    prior: Prior,
    (rule, spread_penalty, retries): (GreedyPrior, f64, usize),
) -> (Vec<f64>, Option<Vec<f64>>) {
    let greedy_only = matches!(rule, GreedyPrior::GreedyReturns | GreedyPrior::RepeatsFail);
    let repeats_fail = rule == GreedyPrior::RepeatsFail;
    let retries = (retries > 0).then(|| Retries::new(w, continues, retries, q.len()));
    let mut v = q.to_vec();
    let mut follow = continues.to_vec();
    let mut fails = timed_out.to_vec();
    if repeats_fail {
        fails.resize(continues.len(), false);
    }
    let mut fit = ReturnsFit {
        weight: total_weights(w, q.len(), None),
        g: vec![0.0; q.len()],
        spread: vec![0.0; q.len()],
        v_re: retries.as_ref().map_or(Vec::new(), |r| q.repeat(r.levels)),
        scratch: ReturnsScratch::default(),
        sweeps_left: max_sweeps,
        spread_penalty,
    };
    loop {
        let ends = Ends {
            follow: &follow,
            fails: &fails,
            floor: prior.value,
            retries: retries.as_ref(),
        };
        fit.converge(w, &mut v, ends, (gamma, tolerance), prior);
        if !greedy_only || fit.sweeps_left == 0 {
            break;
        }
        let vals = (v.as_slice(), fit.v_re.as_slice());
        let cut = cut_non_greedy_steps(w, vals, retries.as_ref(), &mut follow);
        let marked = repeats_fail && mark_repeats_in_place(w, &v, &follow, &mut fails);
        if !cut && !marked {
            break;
        }
    }
    let v_re = retries.is_some().then_some(fit.v_re);
    (v, v_re)
}

/// The buffers and the remaining sweep budget of [`shrunk_returns`].
struct ReturnsFit {
    weight: Vec<f64>,
    g: Vec<f64>,
    /// The spread of each funnel's returns, computed only with a penalty (else all 0).
    spread: Vec<f64>,
    /// The retry values, with [`Ends::retries`] (else empty).
    v_re: Vec<f64>,
    scratch: ReturnsScratch,
    sweeps_left: usize,
    spread_penalty: f64,
}

impl ReturnsFit {
    /// Iterates `v_i = (W_i g_i(v) + c u) / (W_i + c)` with the episodes' ends given by
    /// `ends`, until no value moves by `tolerance` or the budget is spent.
    fn converge(
        &mut self,
        w: &WeightMatrix,
        v: &mut [f64],
        ends: Ends<'_>,
        (gamma, tolerance): (f64, f64),
        prior: Prior,
    ) {
        while self.sweeps_left > 0 {
            self.sweeps_left -= 1;
            let vals = (&*v, self.v_re.as_slice());
            realised_returns_into(w, vals, gamma, ends, &mut self.scratch, &mut self.g);
            if self.spread_penalty > 0.0 {
                returns_spread_into(w, &self.scratch, &self.g, &mut self.spread);
            }
            let weight = if ends.retries.is_some() {
                &self.scratch.den
            } else {
                &self.weight
            };
            let mut change: f64 = 0.0;
            let values = v.iter_mut().zip(&self.g).zip(weight).zip(&self.spread);
            for (((vi, gi), wi), sd) in values {
                let n = wi + prior.count;
                let next =
                    (wi * gi + prior.count * prior.value) / n - self.spread_penalty * sd / n.sqrt();
                change = change.max((next - *vi).abs());
                *vi = next;
            }
            if ends.retries.is_some() {
                change = change.max(self.shrink_retries(v, prior.count));
            }
            if change < tolerance {
                return;
            }
        }
    }

    /// `v_k,i = (W_k,i g_k,i + c v_k-1,i) / (W_k,i + c)` from the retries' sums of the last
    /// returns, level by level (level 0 is `v`); the largest change.
    fn shrink_retries(&mut self, v: &[f64], count: f64) -> f64 {
        let nf = v.len();
        let mut change: f64 = 0.0;
        for at in (0..self.v_re.len()).step_by(nf.max(1)) {
            for (i, &first) in v.iter().enumerate() {
                let below = if at == 0 {
                    first
                } else {
                    self.v_re[at - nf + i]
                };
                let (num, den) = (self.scratch.num_re[at + i], self.scratch.den_re[at + i]);
                let next = (num + count * below) / (den + count);
                change = change.max((next - self.v_re[at + i]).abs());
                self.v_re[at + i] = next;
            }
        }
        change
    }
}

/// Clears `follow[t]` where the next skill after experience `t` is not a greedy one under
/// `v` at the state where it started (its value below the best selectable value there; ties
/// are greedy), the funnels valued after the episode so far with `retries`. Returns whether
/// any flag was cleared.
fn cut_non_greedy_steps(
    w: &WeightMatrix,
    vals: (&[f64], &[f64]),
    retries: Option<&Retries>,
    follow: &mut [bool],
) -> bool {
    let mut cut = false;
    for (t, f) in follow.iter_mut().enumerate() {
        if !*f {
            continue;
        }
        let below = match retries {
            Some(r) => r.next_input_value(w, t, vals) < r.v_next(w, t, vals),
            None => w.q_input(t + 1, vals.0) < w.v_next(w.class[t] as usize, vals.0),
        };
        if below {
            *f = false;
            cut = true;
        }
    }
    cut
}

/// Sets `fails[t]` where experience `t`'s return ends by bootstrapping (`!follow[t]`, not at
/// the goal) and the greedy skill at its next state is its own skill, most weighted on the
/// same funnel as its start state: the greedy policy would repeat the skill from the region
/// it started in, a repeat the record does not show. Returns whether any flag was set.
fn mark_repeats_in_place(w: &WeightMatrix, v: &[f64], follow: &[bool], fails: &mut [bool]) -> bool {
    let mut marked = false;
    for (t, f) in fails.iter_mut().enumerate() {
        if *f || follow[t] {
            continue;
        }
        let c = w.class[t] as usize;
        let own = w.top_input(t);
        if w.cls_bootstrap[c] && own.is_some() && w.greedy_top_funnel(c, v) == own {
            *f = true;
            marked = true;
        }
    }
    marked
}

/// Per funnel, the prior's count plus the total input weight of the experiences (the same
/// in every sweep).
pub(crate) fn total_weights(w: &WeightMatrix, nf: usize, prior: Option<Prior>) -> Vec<f64> {
    let mut den = vec![prior.map_or(0.0, |p| p.count); nf];
    for t in 0..w.len() {
        for (i, wt) in w.inputs(t) {
            den[i] += wt;
        }
    }
    den
}

/// Scratch of the batch sweeps: per funnel the total weight (fixed) and the weighted sum of
/// targets or TD errors, per target class its target.
struct BatchScratch {
    den: Vec<f64>,
    num: Vec<f64>,
    targets: Vec<f64>,
}

/// One batch sweep: every class's target computed once, then one pass accumulates per funnel
/// the weighted sum of the targets (averager) or of the TD errors (regression forms), all
/// under the `q` of the sweep's start, then every `q_i` moves.
fn batch_sweep(
    w: &WeightMatrix,
    q: &mut [f64],
    rule: QUpdate,
    (gamma, alpha): (f64, f64),
    prior: Option<Prior>,
    s: &mut BatchScratch,
) {
    for (c, target) in s.targets.iter_mut().enumerate() {
        *target = w.class_target(c, q, gamma);
    }
    s.num.fill(prior.map_or(0.0, |p| p.count * p.value));
    for (t, &c) in w.class.iter().enumerate() {
        let target = s.targets[c as usize];
        let x = if rule == QUpdate::TargetAverage {
            target
        } else {
            target - w.q_input(t, q)
        };
        for (i, wt) in w.inputs(t) {
            s.num[i] += wt * x;
        }
    }
    for (i, qi) in q.iter_mut().enumerate() {
        let (num, den) = (s.num[i], s.den[i]);
        if den > 0.0 {
            *qi += alpha
                * match rule {
                    QUpdate::TargetAverage => num / den - *qi,
                    QUpdate::BatchAverage => num / den,
                    _ => num,
                };
        }
    }
}

/// Sweeps the chosen update rule over all experiences until the largest change of any `q_i`
/// is below `tolerance` or `max_sweeps` is reached. `q` holds the initial values and receives
/// the result. A non-finite value is an error (the previous values are left in `q`).
/// `prior` (used by `TargetAverage` only) joins every funnel's weighted average of targets.
#[allow(clippy::too_many_arguments)]
pub fn fit_q(
    w: &WeightMatrix,
    q: &mut [f64],
    rule: QUpdate,
    gamma: f64,
    alpha: f64,
    tolerance: f64,
    max_sweeps: usize,
    prior: Option<Prior>,
) -> Result<QFitReport, FunnelError> {
    let nf = q.len();
    let mut report = QFitReport {
        sweeps: 0,
        converged: false,
        max_change: f64::INFINITY,
    };
    if w.is_empty() || nf == 0 {
        report.converged = true;
        report.max_change = 0.0;
        return Ok(report);
    }
    // Every return lies within max|r| / (1 - gamma) of zero; a value far outside that has run
    // away (the fitted values are regression coefficients, so allow a wide margin).
    let r_max = w
        .reward
        .iter()
        .fold(prior.map_or(0.0, |p| p.value.abs()), |m, r| m.max(r.abs()));
    let bound =
        1e3 * (r_max / (1.0 - gamma)).max(1.0) + q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let prior = prior.filter(|_| rule == QUpdate::TargetAverage);
    let mut scratch = BatchScratch {
        den: total_weights(w, nf, prior),
        num: vec![0.0; nf],
        targets: vec![0.0; w.cls_reward.len()],
    };
    let mut prev = q.to_vec();
    for sweep in 1..=max_sweeps {
        prev.copy_from_slice(q);
        match rule {
            QUpdate::PerSample => per_sample_sweep(w, q, gamma, alpha),
            _ => batch_sweep(w, q, rule, (gamma, alpha), prior, &mut scratch),
        }
        let mut max_change: f64 = 0.0;
        for (a, b) in q.iter().zip(&prev) {
            max_change = max_change.max((a - b).abs());
        }
        if !max_change.is_finite() || q.iter().any(|v| !v.is_finite() || v.abs() > bound) {
            q.copy_from_slice(&prev);
            return Err(FunnelError::QDiverged { sweep });
        }
        report.sweeps = sweep;
        report.max_change = max_change;
        if max_change < tolerance {
            report.converged = true;
            break;
        }
    }
    Ok(report)
}
