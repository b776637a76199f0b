//! The experience x funnel weights that value fitting sweeps over, precomputed once per model
//! update ([`WeightMatrix`]).

use std::collections::HashMap;

use crate::model::argmax;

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
pub(crate) struct WeightMatrix {
    pub(crate) in_start: Vec<usize>,
    pub(crate) in_idx: Vec<u32>,
    pub(crate) in_w: Vec<f64>,
    /// Per experience its reward, and its target class.
    pub(crate) reward: Vec<f64>,
    pub(crate) class: Vec<u32>,
    /// Distinct groups: group `g` is `grp_idx`/`grp_w[grp_start[g]..grp_start[g + 1]]`.
    grp_start: Vec<usize>,
    grp_idx: Vec<u32>,
    grp_w: Vec<f64>,
    /// Target classes: reward, bootstrap flag, and the groups
    /// `cls_groups[cls_start[c]..cls_start[c + 1]]`.
    pub(crate) cls_reward: Vec<f64>,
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
        self.in_idx.extend(weights.iter().map(|&(i, _)| i));
        self.in_w.extend(weights.iter().map(|&(_, w)| w));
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
                self.grp_idx.extend(weights.iter().map(|&(i, _)| i));
                self.grp_w.extend(weights.iter().map(|&(_, w)| w));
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
    pub(crate) fn len(&self) -> usize {
        self.reward.len()
    }

    /// Whether there are no experiences.
    pub(crate) fn is_empty(&self) -> bool {
        self.reward.is_empty()
    }

    /// Number of stored non-zero weights (input and next-state, the latter counted once per
    /// experience).
    pub(crate) fn nnz(&self) -> usize {
        self.in_w.len() + self.next_weights
    }

    #[inline]
    pub(crate) fn inputs(&self, t: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = self.in_start[t]..self.in_start[t + 1];
        self.in_idx[r.clone()]
            .iter()
            .zip(&self.in_w[r])
            .map(|(&i, &w)| (i as usize, w))
    }

    /// `Q(z_t, a_t) = sum_i w_i value(i)` over experience `t`'s input weights.
    #[inline]
    pub(crate) fn q_input_by(&self, t: usize, value: impl Fn(usize) -> f64) -> f64 {
        self.inputs(t).map(|(i, w)| w * value(i)).sum()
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

    /// `max_{a'} Q(z', a')` over the groups of class `c` with funnel `i` valued `value(i)`
    /// (ties: the first group), or 0 if there are none or the best value is not finite.
    pub(crate) fn v_next_by(&self, c: usize, value: impl Fn(usize) -> f64 + Copy) -> f64 {
        let mut best: Option<f64> = None;
        for &g in self.groups_of(c) {
            let v = self.group_value(g, value);
            if best.is_none_or(|b| v > b) {
                best = Some(v);
            }
        }
        best.filter(|v| v.is_finite()).unwrap_or(0.0)
    }

    /// The most weighted funnel of experience `t`'s start state (ties: the first; `None`
    /// without inputs).
    pub(crate) fn top_input(&self, t: usize) -> Option<u32> {
        let r = self.in_start[t]..self.in_start[t + 1];
        (!r.is_empty()).then(|| self.in_idx[r.start + argmax(&self.in_w[r])])
    }

    /// The target `r + gamma max_{a'} Q(z', a')` of class `c` (`r` alone without bootstrap).
    pub(crate) fn class_target(&self, c: usize, q: &[f64], gamma: f64) -> f64 {
        self.class_target_by(c, |i| q[i], gamma)
    }

    /// [`WeightMatrix::class_target`] with funnel `i` valued `value(i)`.
    pub(crate) fn class_target_by(
        &self,
        c: usize,
        value: impl Fn(usize) -> f64 + Copy,
        gamma: f64,
    ) -> f64 {
        self.cls_reward[c]
            + if self.cls_bootstrap[c] {
                gamma * self.v_next_by(c, value)
            } else {
                0.0
            }
    }
}

/// Per funnel, the total input weight of the experiences.
pub(crate) fn total_weights(w: &WeightMatrix, nf: usize) -> Vec<f64> {
    let mut den = vec![0.0; nf];
    for t in 0..w.len() {
        for (i, wt) in w.inputs(t) {
            den[i] += wt;
        }
    }
    den
}
