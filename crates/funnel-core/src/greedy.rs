//! The greedy values that the deployed policy ranks: per funnel the mean discounted return its
//! experiences realised while they followed the greedy policy, shrunk by a pessimistic prior,
//! with retry values for a funnel executed again in its episode (docs/ALGORITHM.md).

use crate::qfit::QFitReport;
use crate::weights::WeightMatrix;

/// Pseudo-experiences that shrink every funnel's greedy value: `count` of them, each with
/// the value `value`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Prior {
    /// Number of pseudo-experiences (a weight, like the experiences' own).
    pub count: f64,
    /// Their value: the lowest possible one.
    pub value: f64,
}

/// What [`fit_greedy`] needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct GreedyFitParams {
    pub gamma: f64,
    pub tolerance: f64,
    pub max_sweeps: usize,
    pub prior: Prior,
    /// Retry levels (`FunnelParams::retry_levels`); 0 values a retry like a first try.
    pub retry_levels: usize,
}

/// What [`fit_greedy`] found.
pub(crate) struct GreedyValues {
    /// Per funnel its first-try greedy value.
    pub first: Vec<f64>,
    /// The retry values, level by level (`(k - 1) * funnels + i`); empty without retries.
    pub retries: Vec<f64>,
    /// How the fit ended.
    pub report: QFitReport,
}

/// Buffers of [`returns_into`]: per experience its return, per funnel the sums (those of
/// the retries apart).
#[derive(Default)]
struct ReturnsScratch {
    g: Vec<f64>,
    num: Vec<f64>,
    den: Vec<f64>,
    num_re: Vec<f64>,
    den_re: Vec<f64>,
}

/// The record's retries: per experience the funnel it executed (its most weighted input), the
/// first experience of its episode, and which try of that funnel in the episode it was (0 for
/// the first, at most `levels`). With 0 levels every try is valued as a first try.
struct Retries {
    top: Vec<Option<u32>>,
    start: Vec<usize>,
    level: Vec<usize>,
    levels: usize,
    funnels: usize,
}

impl Retries {
    /// The tries of the episodes that `continues` delimits (experience `t + 1` goes on from
    /// `t` where `continues[t]`), counted up to `levels`, over `funnels` funnels.
    fn new(w: &WeightMatrix, continues: &[bool], levels: usize, funnels: usize) -> Self {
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
        if self.levels == 0 {
            return 0;
        }
        let done = self.top[self.start[t]..=t]
            .iter()
            .filter(|&&g| g == Some(f));
        done.count().min(self.levels)
    }

    /// Funnel `f`'s value after experience `t`: its first-try value in `v`, or the retry
    /// value of its level in `v_re`.
    fn value(&self, t: usize, f: usize, (v, v_re): (&[f64], &[f64])) -> f64 {
        match self.tries(t, f as u32) {
            0 => v[f],
            k => v_re[(k - 1) * self.funnels + f],
        }
    }

    /// Experience `t`'s target `r + gamma max_{a'} Q(z', a')`.
    fn target(&self, w: &WeightMatrix, t: usize, vals: (&[f64], &[f64]), gamma: f64) -> f64 {
        w.class_target_by(w.class[t] as usize, |i| self.value(t, i, vals), gamma)
    }

    /// Whether experience `t + 1`'s skill is worse, at its start, than the best selectable
    /// value there: the step left the greedy policy.
    fn leaves_greedy(&self, w: &WeightMatrix, t: usize, vals: (&[f64], &[f64])) -> bool {
        let value = |i| self.value(t, i, vals);
        w.q_input_by(t + 1, value) < w.v_next_by(w.class[t] as usize, value)
    }
}

/// Per funnel, the input-weighted mean of the discounted returns its experiences realised
/// into `out`: `G_t = r_t + gamma G_{t+1}` where `follow[t]`, else the target under `vals`.
/// `out` averages the first tries and the scratch's `num_re`/`den_re` sum the retries, level
/// by level. A funnel without input weight gets its value in `vals.0`.
fn returns_into(
    w: &WeightMatrix,
    vals: (&[f64], &[f64]),
    (gamma, follow): (f64, &[bool]),
    retries: &Retries,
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
        g[t] = if follow[t] {
            w.reward[t] + gamma * next
        } else {
            retries.target(w, t, vals, gamma)
        };
        next = g[t];
    }
    let nf = vals.0.len();
    let nr = retries.levels * nf;
    for (buf, len) in [
        (&mut *num, nf),
        (&mut *den, nf),
        (&mut *num_re, nr),
        (&mut *den_re, nr),
    ] {
        buf.clear();
        buf.resize(len, 0.0);
    }
    for (t, gt) in g.iter().enumerate() {
        let (n, d, at) = match retries.level[t] {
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
            vals.0[i]
        };
    }
}

/// The greedy values: the fixed point of `v_i = (W_i g_i(v) + c u) / (W_i + c)`, each
/// funnel's realised return `g_i` shrunk once by the prior (`c` pseudo-experiences of value
/// `u`), where an episode's return is cut where its next skill was not the greedy one under
/// `v` and bootstraps from the best value there (Watkins' cut, Sutton and Barto 2018,
/// section 12.10). The cuts start from the uncut fixed point; after each fixed point the
/// steps that leave its greedy policy are cut, and a cut step stays cut, so the cuts settle.
/// With retry levels, the experiences that executed a funnel for the `k`-th time in their
/// episode form its retry value of level `min(k - 1, levels)`, shrunk towards the level
/// below, and every bootstrap and cut values each funnel by the tries its episode made so
/// far. Starts from `q`; `continues[t]` says whether experience `t + 1` goes on from `t`.
pub(crate) fn fit_greedy(
    w: &WeightMatrix,
    q: &[f64],
    continues: &[bool],
    p: GreedyFitParams,
) -> GreedyValues {
    let retries = Retries::new(w, continues, p.retry_levels, q.len());
    let mut v = q.to_vec();
    let mut follow = continues.to_vec();
    let mut fit = ReturnsFit {
        g: vec![0.0; q.len()],
        v_re: q.repeat(retries.levels),
        scratch: ReturnsScratch::default(),
        sweeps_left: p.max_sweeps,
        report: QFitReport {
            sweeps: 0,
            converged: false,
            max_change: f64::INFINITY,
        },
    };
    loop {
        let settled = fit.converge(w, &mut v, (&follow, &retries), p);
        let vals = (v.as_slice(), fit.v_re.as_slice());
        let cut = cut_non_greedy_steps(w, vals, &retries, &mut follow);
        if !cut || fit.sweeps_left == 0 {
            fit.report.converged = settled && !cut;
            break;
        }
    }
    GreedyValues {
        first: v,
        retries: fit.v_re,
        report: fit.report,
    }
}

/// The buffers, the remaining sweep budget and the report of [`fit_greedy`].
struct ReturnsFit {
    g: Vec<f64>,
    /// The retry values (empty without retries).
    v_re: Vec<f64>,
    scratch: ReturnsScratch,
    sweeps_left: usize,
    report: QFitReport,
}

impl ReturnsFit {
    /// Iterates `v_i = (W_i g_i(v) + c u) / (W_i + c)` with the returns followed where
    /// `follow` says, until no value moves by the tolerance (then `true`) or the budget is
    /// spent.
    fn converge(
        &mut self,
        w: &WeightMatrix,
        v: &mut [f64],
        (follow, retries): (&[bool], &Retries),
        p: GreedyFitParams,
    ) -> bool {
        let prior = p.prior;
        while self.sweeps_left > 0 {
            self.sweeps_left -= 1;
            let vals = (&*v, self.v_re.as_slice());
            let ends = (p.gamma, follow);
            returns_into(w, vals, ends, retries, &mut self.scratch, &mut self.g);
            let mut change: f64 = 0.0;
            for ((vi, gi), wi) in v.iter_mut().zip(&self.g).zip(&self.scratch.den) {
                let next = (wi * gi + prior.count * prior.value) / (wi + prior.count);
                change = change.max((next - *vi).abs());
                *vi = next;
            }
            change = change.max(self.shrink_retries(v, prior.count));
            self.report.sweeps += 1;
            self.report.max_change = change;
            if change < p.tolerance {
                return true;
            }
        }
        false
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

/// Clears `follow[t]` where the next skill after experience `t` is not a greedy one at the
/// state where it started (ties are greedy). Returns whether any flag was cleared.
fn cut_non_greedy_steps(
    w: &WeightMatrix,
    vals: (&[f64], &[f64]),
    retries: &Retries,
    follow: &mut [bool],
) -> bool {
    let mut cut = false;
    for (t, f) in follow.iter_mut().enumerate() {
        if *f && retries.leaves_greedy(w, t, vals) {
            *f = false;
            cut = true;
        }
    }
    cut
}
