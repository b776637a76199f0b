//! The learned model: regions, funnels, rewards, values, and the policy over them
//! (Sec. III-B and IV-A).

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::algorithm1::{ClusterReport, algorithm1};
use crate::chi2::chi2_quantile;
use crate::features::regulariser;
use crate::greedy::{GreedyFitParams, Prior, fit_greedy};
use crate::migrate::{Stored, upgrade_model_params};
use crate::qfit::{QFitParams, QFitReport, fit_q};
use crate::weights::WeightMatrix;
use crate::{
    AugmentedState, Experience, FunnelConfig, FunnelError, FunnelParams, Gaussian, SkillGate,
    SkillId, StateLayout, Terminal, WEIGHT_FLOOR, validate_experiences,
};

/// Where a region came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum RegionOrigin {
    /// Algorithm 1 (after the cross-skill merge), fitted to `samples` input states.
    Clustered {
        /// Number of input states behind the Gaussian.
        samples: usize,
    },
    /// A novelty region centred on the input state of experience `experience`, which was an
    /// outlier for every region before it (docs/DECISIONS.md, section 3).
    Novel {
        /// Index of the experience.
        experience: usize,
    },
}

/// An input region `phi`: one Gaussian over augmented states, shared by the skills whose
/// funnels start there.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Region {
    /// The input distribution.
    pub gaussian: Gaussian,
    /// Where it came from.
    pub origin: RegionOrigin,
}

/// A funnel: a (region, skill) pair with its expected reward `r_i` and value `q_i`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Funnel {
    /// Index of the input region.
    pub region: usize,
    /// The skill.
    pub skill: SkillId,
    /// Expected reward `r_i` (weighted average over the skill's experiences).
    pub reward: f64,
    /// Value `q_i`.
    pub q: f64,
    /// Pessimistic value for the greedy policy (`FunnelParams::greedy_prior_count`); `None`
    /// when that is 0, and then the greedy policy uses `q`.
    #[serde(default)]
    pub q_greedy: Option<f64>,
    /// Greedy values of executing the funnel again in an episode that already executed it
    /// (`FunnelParams::greedy_retry_values`): entry `k - 1` for the `(k + 1)`-th try, the
    /// last one also for every later try. Empty otherwise, and then a retry is valued like
    /// a first try.
    #[serde(default)]
    pub q_retries: Vec<f64>,
}

impl Funnel {
    /// A new funnel, before any reward or value is fitted.
    fn new(region: usize, skill: SkillId) -> Self {
        Self {
            region,
            skill,
            reward: 0.0,
            q: 0.0,
            q_greedy: None,
            q_retries: Vec::new(),
        }
    }

    /// Drops the greedy and retry values.
    fn clear_greedy(&mut self) {
        self.q_greedy = None;
        self.q_retries.clear();
    }
}

/// What a model update did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Algorithm 1's counts (only for the initial fit).
    pub clusters: Option<ClusterReport>,
    /// Regions after the update.
    pub regions: usize,
    /// Novelty regions added by this update.
    pub novel_regions: usize,
    /// Funnels after the update.
    pub funnels: usize,
    /// Non-zero weights stored for Q fitting.
    pub weights: usize,
    /// How the mean values' fit ended.
    pub q_fit: QFitReport,
    /// How the greedy values' fit ended (`None` with `greedy_prior_count` 0, which fits
    /// none). A fit that did not converge within `max_sweeps` leaves values that are not
    /// yet the greedy policy's own ([`FitReport::warnings`]).
    #[serde(default)]
    pub greedy_fit: Option<QFitReport>,
}

impl FitReport {
    /// A warning for each value fit that stopped at `max_sweeps` before it converged (its
    /// values are then not yet the fixed point the policy assumes); empty when both did.
    pub fn warnings(&self) -> Vec<String> {
        let fits = [
            ("mean values", Some(self.q_fit)),
            ("greedy values", self.greedy_fit),
        ];
        let unconverged = fits.into_iter().filter_map(|(what, r)| Some((what, r?)));
        unconverged
            .filter(|(_, r)| !r.converged)
            .map(|(what, r)| {
                format!(
                    "the {what} did not converge in {} sweeps (largest change {:.3e}); raise \
                     `max_sweeps` or `tolerance`",
                    r.sweeps, r.max_change
                )
            })
            .collect()
    }
}

/// Scratch memory for queries, owned by the caller so queries never allocate once warm.
#[derive(Clone, Debug, Default)]
pub struct QueryScratch {
    feat: Vec<f64>,
    log_r: Vec<f64>,
    weights: Vec<(u32, f64)>,
    skills: Vec<usize>,
    values: Vec<(SkillId, f64)>,
}

impl QueryScratch {
    /// The current region of the state the last query was at (what
    /// [`FunnelModel::current_region`] returned for it), without computing it again.
    pub(crate) fn last_region(&self) -> usize {
        argmax(&self.log_r)
    }
}

/// Version of the model file format written by [`FunnelModel::to_ron`];
/// [`FunnelModel::from_ron`] reads every version from 1 ([`crate::migrate`]).
pub const MODEL_FORMAT_VERSION: u32 = 3;

/// The learned multimodal transition model with its values.
///
/// Plain data: fitting and queries are methods over it, with no hidden state that changes
/// results. Serialises to RON ([`FunnelModel::to_ron`]) and loads back identically.
#[derive(Clone, Debug, PartialEq)]
pub struct FunnelModel {
    config: FunnelConfig,
    layout: StateLayout,
    regions: Vec<Region>,
    funnels: Vec<Funnel>,
    experiences_seen: usize,
    /// Derived: skills with funnels, ascending, and their funnel indices.
    by_skill: Vec<(SkillId, Vec<u32>)>,
    /// Derived: per region, indices into `by_skill` of the skills with a funnel there,
    /// ascending (`rebuild_index` pushes them in the order of `by_skill`).
    region_skills: Vec<Vec<usize>>,
}

#[derive(Serialize, Deserialize)]
struct ModelFile {
    format_version: u32,
    params: Stored<FunnelParams>,
    layout: StateLayout,
    experiences_seen: usize,
    regions: Vec<Region>,
    funnels: Vec<Funnel>,
}

/// Normalised weights from log-weights (log-sum-exp), dropping those below `floor` and
/// renormalising. `out` receives (index, weight).
fn normalise(
    log_w: impl Iterator<Item = (u32, f64)> + Clone,
    floor: f64,
    out: &mut Vec<(u32, f64)>,
) {
    out.clear();
    let max = log_w
        .clone()
        .map(|(_, l)| l)
        .fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return;
    }
    let total: f64 = log_w.clone().map(|(_, l)| (l - max).exp()).sum();
    out.extend(
        log_w
            .map(|(i, l)| (i, (l - max).exp() / total))
            .filter(|&(_, w)| w >= floor),
    );
    let kept: f64 = out.iter().map(|&(_, w)| w).sum();
    for (_, w) in out.iter_mut() {
        *w /= kept;
    }
}

/// Per funnel, the average reward of its skill's experiences weighted by the unnormalised
/// region density `phi_i(z_t)`, accumulated in log space (online log-sum-exp).
struct RewardAverages {
    max: Vec<f64>,
    sum: Vec<f64>,
    rsum: Vec<f64>,
}

impl RewardAverages {
    fn new(n: usize) -> Self {
        Self {
            max: vec![f64::NEG_INFINITY; n],
            sum: vec![0.0; n],
            rsum: vec![0.0; n],
        }
    }

    /// Adds reward `r` to funnel `i` with log weight `l`.
    fn add(&mut self, i: usize, l: f64, r: f64) {
        if l > self.max[i] {
            let scale = (self.max[i] - l).exp();
            self.sum[i] = self.sum[i] * scale + 1.0;
            self.rsum[i] = self.rsum[i] * scale + r;
            self.max[i] = l;
        } else {
            let x = (l - self.max[i]).exp();
            self.sum[i] += x;
            self.rsum[i] += x * r;
        }
    }

    /// Funnel `i`'s average, 0 without experiences.
    fn mean(&self, i: usize) -> f64 {
        if self.sum[i] > 0.0 {
            self.rsum[i] / self.sum[i]
        } else {
            0.0
        }
    }
}

impl FunnelModel {
    /// Learns a model from exploration experiences: Algorithm 1 and the cross-skill merge give
    /// the regions, then [`FunnelModel::update`] adds novelty regions, funnels, rewards and
    /// values.
    pub fn fit(
        experiences: &[Experience],
        config: &FunnelConfig,
    ) -> Result<(Self, FitReport), FunnelError> {
        let layout = validate_experiences(experiences, None)?;
        let a1 = algorithm1(experiences, layout, config)?;
        let regions: Vec<Region> = a1
            .regions
            .into_iter()
            .map(|(gaussian, members)| Region {
                gaussian,
                origin: RegionOrigin::Clustered {
                    samples: members.len(),
                },
            })
            .collect();
        let funnels = a1
            .funnels
            .iter()
            .map(|&(region, skill)| Funnel::new(region, skill))
            .collect();
        let mut model = Self {
            config: config.clone(),
            layout,
            regions,
            funnels,
            experiences_seen: 0,
            by_skill: Vec::new(),
            region_skills: Vec::new(),
        };
        model.rebuild_index();
        let mut report = model.update(experiences)?;
        report.clusters = Some(a1.report);
        Ok((model, report))
    }

    /// Updates the model with the experiences seen so far (the same append-only log the model
    /// was fitted on, possibly longer): regions stay fixed except for novelty regions added
    /// for new outlier input states; a funnel is added for every (region of `z_t`, `a_t`) pair
    /// not yet present; rewards are recomputed and Q refitted, warm-started from the current
    /// values. On error the model is left unchanged.
    pub fn update(&mut self, experiences: &[Experience]) -> Result<FitReport, FunnelError> {
        validate_experiences(experiences, Some(self.layout))?;
        let mut next = self.clone();
        let report = next.update_inner(experiences)?;
        *self = next;
        Ok(report)
    }

    fn feature_dim(&self) -> usize {
        self.layout.feature_dim(self.config.use_contact_modes)
    }

    fn update_inner(&mut self, experiences: &[Experience]) -> Result<FitReport, FunnelError> {
        // Funnels that already carry fitted values (none before the first update).
        let fitted = if self.experiences_seen == 0 {
            0
        } else {
            self.funnels.len()
        };
        let regions_before = self.regions.len();
        self.add_novelty_regions(experiences)?;
        self.experiences_seen = self.experiences_seen.max(experiences.len());
        if self.regions.is_empty() {
            return Err(FunnelError::InvalidModel {
                reason: "no regions: every experience was DBSCAN noise; lower `min_samples`, \
                         raise `eps_s`, or enable `novelty`"
                    .into(),
            });
        }
        let region_of_next = self.add_funnels(experiences);
        let w = self.weights_and_rewards(experiences, &region_of_next)?;

        // Q fitting, warm-started (new funnels start at their expected reward).
        let cfg = self.config.clone();
        let mut q: Vec<f64> = self
            .funnels
            .iter()
            .enumerate()
            .map(|(i, f)| if i < fitted { f.q } else { f.reward })
            .collect();
        let q_fit = fit_q(&w, &mut q, QFitParams::from(&cfg))?;
        for (f, v) in self.funnels.iter_mut().zip(&q) {
            f.q = *v;
        }
        let greedy_fit = self.fit_greedy_values(&w, &q, experiences);
        Ok(FitReport {
            clusters: None,
            regions: self.regions.len(),
            novel_regions: self.regions.len() - regions_before,
            funnels: self.funnels.len(),
            weights: w.nnz(),
            q_fit,
            greedy_fit,
        })
    }

    /// Step 1 of an update: a novelty region for every new input state that is an outlier
    /// for every region.
    fn add_novelty_regions(&mut self, experiences: &[Experience]) -> Result<(), FunnelError> {
        let cfg = &self.config;
        if !cfg.novelty || experiences.len() <= self.experiences_seen {
            return Ok(());
        }
        let with_mode = cfg.use_contact_modes;
        let d = self.feature_dim();
        let mut feat = Vec::with_capacity(d);
        let threshold = chi2_quantile(cfg.novelty_quantile, d);
        let var = regulariser(
            self.layout,
            with_mode,
            cfg.novelty_var_pose,
            cfg.novelty_var_mode,
        );
        for (t, e) in experiences.iter().enumerate().skip(self.experiences_seen) {
            e.z.features_into(with_mode, &mut feat);
            let outlier = self
                .regions
                .iter()
                .all(|r| r.gaussian.mahalanobis_sq(&feat) > threshold);
            if outlier {
                let mut cov = vec![0.0; d * d];
                for k in 0..d {
                    cov[k * d + k] = var[k];
                }
                self.regions.push(Region {
                    gaussian: Gaussian::new(feat.clone(), cov)?,
                    origin: RegionOrigin::Novel { experience: t },
                });
            }
        }
        Ok(())
    }

    /// Step 2: a funnel for every (region of `z_t`, `a_t`) pair not yet present. Returns the
    /// region of every `z_next`.
    fn add_funnels(&mut self, experiences: &[Experience]) -> Vec<usize> {
        let with_mode = self.config.use_contact_modes;
        let d = self.feature_dim();
        let (mut feat, mut feat_next) = (Vec::with_capacity(d), Vec::with_capacity(d));
        let mut log_r = vec![0.0; self.regions.len()];
        let mut region_of_next = Vec::with_capacity(experiences.len());
        for e in experiences {
            e.z.features_into(with_mode, &mut feat);
            let r = self.argmax_region(&feat, &mut log_r);
            if !self
                .funnels
                .iter()
                .any(|f| f.region == r && f.skill == e.skill)
            {
                self.funnels.push(Funnel::new(r, e.skill));
            }
            e.z_next.features_into(with_mode, &mut feat_next);
            region_of_next.push(self.argmax_region(&feat_next, &mut log_r));
        }
        self.rebuild_index();
        region_of_next
    }

    /// Step 3: the weight matrix of the Q fit (input and successor weights per experience)
    /// and every funnel's expected reward `r_i`.
    fn weights_and_rewards(
        &mut self,
        experiences: &[Experience],
        region_of_next: &[usize],
    ) -> Result<WeightMatrix, FunnelError> {
        let cfg = self.config.clone();
        let with_mode = cfg.use_contact_modes;
        let d = self.feature_dim();
        let (mut feat, mut feat_next) = (Vec::with_capacity(d), Vec::with_capacity(d));
        let mut log_r = vec![0.0; self.regions.len()];
        let nf = self.funnels.len();
        let mut w = WeightMatrix::new();
        let mut rewards = RewardAverages::new(nf);
        let mut buf = Vec::new();
        let all_skills: Vec<usize> = (0..self.by_skill.len()).collect();
        for (t, e) in experiences.iter().enumerate() {
            e.z.features_into(with_mode, &mut feat);
            self.region_log_densities_into(&feat, &mut log_r);
            let s = self
                .skill_index(e.skill)
                .ok_or_else(|| FunnelError::InvalidModel {
                    reason: format!("experience {t}: skill {} has no funnel", e.skill),
                })?;
            for &i in &self.by_skill[s].1 {
                rewards.add(i as usize, log_r[self.funnels[i as usize].region], e.reward);
            }
            self.skill_weights(s, &log_r, WEIGHT_FLOOR, &mut buf);
            w.push_input(&buf);
            // A timeout is not a state of the MDP: it bootstraps (docs/DECISIONS.md, 5).
            let bootstrap = e.terminal != Some(Terminal::Goal);
            if bootstrap {
                e.z_next.features_into(with_mode, &mut feat_next);
                self.region_log_densities_into(&feat_next, &mut log_r);
                let r_next = region_of_next[t];
                let allowed: &[usize] = match cfg.gate {
                    SkillGate::Region if !self.region_skills[r_next].is_empty() => {
                        &self.region_skills[r_next]
                    }
                    _ => &all_skills,
                };
                for &s in allowed {
                    self.skill_weights(s, &log_r, WEIGHT_FLOOR, &mut buf);
                    w.push_next_group(&buf);
                }
            }
            w.finish_experience(e.reward, bootstrap);
        }
        for (i, f) in self.funnels.iter_mut().enumerate() {
            f.reward = rewards.mean(i);
        }
        Ok(w)
    }

    /// The same model under the paper's greedy rule: `greedy_prior_count` 0 and no
    /// pessimistic values, so [`FunnelModel::greedy`] ranks the mean values `q`. This is the
    /// model a run with count 0 would have had: the prior never changes `q`.
    pub fn without_greedy_prior(mut self) -> Self {
        let mut params = self.config.params().clone();
        params.greedy_prior_count = 0.0;
        // A count of 0 is valid whenever the model's other parameters were.
        if let Ok(config) = params.check() {
            self.config = config;
            self.funnels.iter_mut().for_each(Funnel::clear_greedy);
        }
        self
    }

    /// The greedy values ([`crate::FunnelParams::greedy_prior_count`] and
    /// [`crate::FunnelParams::greedy_retry_values`]), or none at count 0. Returns how their
    /// fit ended.
    fn fit_greedy_values(
        &mut self,
        w: &WeightMatrix,
        q: &[f64],
        experiences: &[Experience],
    ) -> Option<QFitReport> {
        let cfg = &self.config;
        if cfg.greedy_prior_count == 0.0 {
            self.funnels.iter_mut().for_each(Funnel::clear_greedy);
            return None;
        }
        let params = GreedyFitParams {
            gamma: cfg.gamma,
            tolerance: cfg.tolerance,
            max_sweeps: cfg.max_sweeps,
            prior: Prior {
                count: cfg.greedy_prior_count,
                value: value_floor(experiences, cfg.gamma),
            },
            retry_levels: cfg.retry_levels(),
        };
        let values = fit_greedy(w, q, &continues(experiences), params);
        let nf = self.funnels.len();
        for (i, (f, v)) in self.funnels.iter_mut().zip(values.first).enumerate() {
            f.q_greedy = Some(v);
            f.q_retries.clear();
            f.q_retries
                .extend(values.retries.iter().skip(i).step_by(nf.max(1)));
        }
        Some(values.report)
    }

    /// The same model with another `greedy_prior_count`, refitted on `experiences`, the log
    /// the model has seen (it may be longer; only the first
    /// [`FunnelModel::experiences_seen`] count). Regions, funnels and the mean values `q`
    /// stay what they were (within the fit's tolerance), so this is the greedy policy a run
    /// with that count would have evaluated: it never changes the training data.
    ///
    /// # Errors
    /// An invalid count, or a log shorter than what the model has seen or of another layout.
    pub fn with_greedy_prior_count(
        &self,
        count: f64,
        experiences: &[Experience],
    ) -> Result<Self, FunnelError> {
        self.with_greedy_params(experiences, |p| p.greedy_prior_count = count)
    }

    /// The same model with this many retry values per funnel (`greedy_retry_values`),
    /// refitted on `experiences` as [`FunnelModel::with_greedy_prior_count`] does.
    ///
    /// # Errors
    /// A number above 16, or a log shorter than what the model has seen or of another
    /// layout.
    pub fn with_greedy_retry_values(
        &self,
        n: usize,
        experiences: &[Experience],
    ) -> Result<Self, FunnelError> {
        self.with_greedy_params(experiences, |p| p.greedy_retry_values = n)
    }

    fn with_greedy_params(
        &self,
        experiences: &[Experience],
        set: impl FnOnce(&mut FunnelParams),
    ) -> Result<Self, FunnelError> {
        let seen = self.experiences_seen;
        let log = experiences
            .get(..seen)
            .ok_or_else(|| FunnelError::InvalidModel {
                reason: format!(
                    "the model has seen {seen} experiences, the log holds {}",
                    experiences.len()
                ),
            })?;
        let mut params = self.config.params().clone();
        set(&mut params);
        validate_experiences(log, Some(self.layout))?;
        let mut next = self.clone();
        next.config = params.check()?;
        next.update_inner(log)?;
        Ok(next)
    }

    fn rebuild_index(&mut self) {
        let mut skills: Vec<SkillId> = self.funnels.iter().map(|f| f.skill).collect();
        skills.sort_unstable();
        skills.dedup();
        self.by_skill = skills
            .iter()
            .map(|&s| {
                let idx = (0..self.funnels.len() as u32)
                    .filter(|&i| self.funnels[i as usize].skill == s)
                    .collect();
                (s, idx)
            })
            .collect();
        self.region_skills = vec![Vec::new(); self.regions.len()];
        for (s, (_, idx)) in self.by_skill.iter().enumerate() {
            for &i in idx {
                let r = self.funnels[i as usize].region;
                if !self.region_skills[r].contains(&s) {
                    self.region_skills[r].push(s);
                }
            }
        }
    }

    fn skill_index(&self, skill: SkillId) -> Option<usize> {
        self.by_skill.binary_search_by_key(&skill, |(s, _)| *s).ok()
    }

    fn region_log_densities_into(&self, feat: &[f64], out: &mut Vec<f64>) {
        out.clear();
        out.extend(self.regions.iter().map(|r| r.gaussian.log_pdf(feat)));
    }

    fn argmax_region(&self, feat: &[f64], log_r: &mut Vec<f64>) -> usize {
        self.region_log_densities_into(feat, log_r);
        argmax(log_r)
    }

    /// The checked hyperparameters the model was learned with.
    pub fn config(&self) -> &FunnelConfig {
        &self.config
    }

    /// Dimensions of the states the model expects.
    pub fn layout(&self) -> StateLayout {
        self.layout
    }

    /// The regions (input Gaussians).
    pub fn regions(&self) -> &[Region] {
        &self.regions
    }

    /// The funnels.
    pub fn funnels(&self) -> &[Funnel] {
        &self.funnels
    }

    /// Skills that have at least one funnel, ascending.
    pub fn skills(&self) -> impl Iterator<Item = SkillId> + '_ {
        self.by_skill.iter().map(|(s, _)| *s)
    }

    /// Number of experiences the model has been updated with.
    pub fn experiences_seen(&self) -> usize {
        self.experiences_seen
    }

    /// Value of a region: the largest `q_i` of its funnels, `None` if it has none.
    pub fn region_value(&self, region: usize) -> Option<f64> {
        let funnels = self.funnels.iter().filter(|f| f.region == region);
        funnels.map(|f| f.q).reduce(f64::max)
    }

    /// The model's feature vector of `z` (`[pose, object, mode]`, or without the mode).
    ///
    /// # Errors
    /// If `z` does not have the model's layout, or holds a NaN or infinite value.
    pub fn features_into(&self, z: &AugmentedState, out: &mut Vec<f64>) -> Result<(), FunnelError> {
        if z.layout() != self.layout {
            return Err(FunnelError::StateLayoutMismatch {
                found: z.layout(),
                expected: self.layout,
            });
        }
        if let Some(field) = z.first_non_finite() {
            return Err(FunnelError::NonFiniteState { field });
        }
        z.features_into(self.config.use_contact_modes, out);
        Ok(())
    }

    /// `ln phi_r(z)` for every region (index = region), in `scratch`.
    #[track_caller]
    pub fn region_log_densities<'s>(
        &self,
        z: &AugmentedState,
        scratch: &'s mut QueryScratch,
    ) -> Result<&'s [f64], FunnelError> {
        self.features_into(z, &mut scratch.feat)?;
        self.region_log_densities_into(&scratch.feat, &mut scratch.log_r);
        Ok(&scratch.log_r)
    }

    /// The current region `argmax_r phi_r(z)` (ties: lowest index).
    #[track_caller]
    pub fn current_region(
        &self,
        z: &AugmentedState,
        scratch: &mut QueryScratch,
    ) -> Result<usize, FunnelError> {
        Ok(argmax(self.region_log_densities(z, scratch)?))
    }

    /// [`normalise`] over the funnels of skill `by_skill[s]`, each at the log-density in
    /// `log_r` of its region.
    fn skill_weights(&self, s: usize, log_r: &[f64], floor: f64, out: &mut Vec<(u32, f64)>) {
        let log_w = |&i: &u32| (i, log_r[self.funnels[i as usize].region]);
        normalise(self.by_skill[s].1.iter().map(log_w), floor, out);
    }

    fn skill_value_of(
        &self,
        s: usize,
        log_r: &[f64],
        buf: &mut Vec<(u32, f64)>,
        value: impl Fn(&Funnel) -> f64,
    ) -> f64 {
        self.skill_weights(s, log_r, 0.0, buf);
        buf.iter()
            .map(|&(i, w)| w * value(&self.funnels[i as usize]))
            .sum()
    }

    /// `Q(z, a)` for every selectable skill at `z` (the model's gate decides which; see
    /// [`SkillGate`]), ascending by skill id. The slice lives in `scratch`.
    #[track_caller]
    pub fn q_values<'s>(
        &self,
        z: &AugmentedState,
        scratch: &'s mut QueryScratch,
    ) -> Result<&'s [(SkillId, f64)], FunnelError> {
        self.values_into(z, scratch, |f| f.q)
    }

    /// The values the greedy policy ranks, for every selectable skill at `z`: the
    /// pessimistic values of `FunnelParams::greedy_prior_count` (`Q(z, a)` when it is 0).
    #[track_caller]
    pub fn greedy_values<'s>(
        &self,
        z: &AugmentedState,
        scratch: &'s mut QueryScratch,
    ) -> Result<&'s [(SkillId, f64)], FunnelError> {
        self.values_into(z, scratch, |f| f.q_greedy.unwrap_or(f.q))
    }

    #[track_caller]
    fn values_into<'s>(
        &self,
        z: &AugmentedState,
        scratch: &'s mut QueryScratch,
        value: impl Fn(&Funnel) -> f64 + Copy,
    ) -> Result<&'s [(SkillId, f64)], FunnelError> {
        let region = self.current_region(z, scratch)?;
        scratch.skills.clear();
        match self.config.gate {
            SkillGate::Region if !self.region_skills[region].is_empty() => {
                scratch
                    .skills
                    .extend_from_slice(&self.region_skills[region]);
            }
            _ => scratch.skills.extend(0..self.by_skill.len()),
        }
        scratch.values.clear();
        for k in 0..scratch.skills.len() {
            let s = scratch.skills[k];
            let v = self.skill_value_of(s, &scratch.log_r, &mut scratch.weights, value);
            scratch.values.push((self.by_skill[s].0, v));
        }
        Ok(&scratch.values)
    }

    /// `Q(z, a)` for one skill with the literal normalised weights (whether or not the gate
    /// allows it at `z`); `None` if the skill has no funnel.
    #[track_caller]
    pub fn q_value(
        &self,
        z: &AugmentedState,
        skill: SkillId,
        scratch: &mut QueryScratch,
    ) -> Result<Option<f64>, FunnelError> {
        let Some(s) = self.skill_index(skill) else {
            return Ok(None);
        };
        self.current_region(z, scratch)?;
        let value = self.skill_value_of(s, &scratch.log_r, &mut scratch.weights, |f| f.q);
        Ok(Some(value))
    }

    /// The locally weighted mixture weights of `P(z'|z, a)`: for each funnel `i` of skill `a`,
    /// `phi_i(z) / sum_j phi_j(z)` (Sec. III-B), into `out` as (funnel index, weight).
    #[track_caller]
    pub fn transition_weights(
        &self,
        z: &AugmentedState,
        skill: SkillId,
        scratch: &mut QueryScratch,
        out: &mut Vec<(usize, f64)>,
    ) -> Result<(), FunnelError> {
        out.clear();
        let Some(s) = self.skill_index(skill) else {
            return Ok(());
        };
        self.current_region(z, scratch)?;
        self.skill_weights(s, &scratch.log_r, 0.0, &mut scratch.weights);
        out.extend(scratch.weights.iter().map(|&(i, w)| (i as usize, w)));
        Ok(())
    }

    /// The reward function `r(z, a) = sum_i r_i phi_i(z) / sum_j phi_j(z)` over the funnels of
    /// `a`; `None` if the skill has no funnel.
    #[track_caller]
    pub fn reward(
        &self,
        z: &AugmentedState,
        skill: SkillId,
        scratch: &mut QueryScratch,
    ) -> Result<Option<f64>, FunnelError> {
        let mut w = Vec::new();
        self.transition_weights(z, skill, scratch, &mut w)?;
        if w.is_empty() {
            return Ok(None);
        }
        Ok(Some(
            w.iter().map(|&(i, wt)| wt * self.funnels[i].reward).sum(),
        ))
    }

    /// The greedy skill `argmax_a` of [`FunnelModel::greedy_values`] over the selectable
    /// skills (ties: lowest id);
    /// `None` if the model has no funnels.
    #[track_caller]
    pub fn greedy(
        &self,
        z: &AugmentedState,
        scratch: &mut QueryScratch,
    ) -> Result<Option<SkillId>, FunnelError> {
        Ok(best_skill(self.greedy_values(z, scratch)?))
    }

    /// The greedy values at `z` in an episode that has executed skill `s` from region `r`
    /// `executed(r, s)` times: such a funnel is valued by its retry value for that many
    /// tries ([`Funnel::q_retries`], the last one for any more) where it has them, every
    /// other as in [`FunnelModel::greedy_values`].
    #[track_caller]
    pub fn greedy_values_after<'s>(
        &self,
        z: &AugmentedState,
        executed: impl Fn(usize, SkillId) -> usize,
        scratch: &'s mut QueryScratch,
    ) -> Result<&'s [(SkillId, f64)], FunnelError> {
        let executed = &executed;
        self.values_into(z, scratch, move |f| {
            let tries = if f.q_retries.is_empty() {
                0
            } else {
                executed(f.region, f.skill).min(f.q_retries.len())
            };
            match tries {
                0 => f.q_greedy.unwrap_or(f.q),
                k => f.q_retries[k - 1],
            }
        })
    }

    /// Draws a skill from the softmax policy `pi(a|z) ∝ exp(Q(z, a) / T)` over the selectable
    /// skills, with the model's temperature `T`; `None` if the model has no funnels.
    #[track_caller]
    pub fn sample<R: Rng + ?Sized>(
        &self,
        z: &AugmentedState,
        rng: &mut R,
        scratch: &mut QueryScratch,
    ) -> Result<Option<SkillId>, FunnelError> {
        let temperature = self.config.temperature;
        let values = self.q_values(z, scratch)?;
        Ok(softmax_draw(values, temperature, rng))
    }

    /// The model as RON text (format version [`MODEL_FORMAT_VERSION`]).
    pub fn to_ron(&self) -> Result<String, FunnelError> {
        let file = ModelFile {
            format_version: MODEL_FORMAT_VERSION,
            params: Stored::current(self.config.params().clone()),
            layout: self.layout,
            experiences_seen: self.experiences_seen,
            regions: self.regions.clone(),
            funnels: self.funnels.clone(),
        };
        ron::ser::to_string_pretty(&file, ron::ser::PrettyConfig::default().struct_names(true))
            .map_err(|e| FunnelError::Serialise {
                message: e.to_string(),
            })
    }

    /// Loads a model written by [`FunnelModel::to_ron`]. Everything is validated before the
    /// model is returned: parameters, version, dimensions, indices and values; a malformed
    /// file gives its line and column.
    pub fn from_ron(text: &str) -> Result<Self, FunnelError> {
        let file: ModelFile = ron::from_str(text).map_err(|e| FunnelError::ModelParse {
            line: e.span.start.line,
            col: e.span.start.col,
            message: e.code.to_string(),
        })?;
        if !(1..=MODEL_FORMAT_VERSION).contains(&file.format_version) {
            return Err(FunnelError::UnsupportedVersion {
                found: file.format_version,
                expected: MODEL_FORMAT_VERSION,
            });
        }
        let params = upgrade_model_params(file.params, file.format_version)
            .map_err(|reason| FunnelError::InvalidModel { reason })?;
        let config = params.check()?;
        let d = file.layout.feature_dim(config.use_contact_modes);
        let bad = |reason: String| FunnelError::InvalidModel { reason };
        for (r, region) in file.regions.iter().enumerate() {
            if region.gaussian.dim() != d {
                return Err(bad(format!(
                    "region {r} has dimension {}, layout gives {d}",
                    region.gaussian.dim()
                )));
            }
        }
        let mut seen = std::collections::HashSet::new();
        for (i, f) in file.funnels.iter().enumerate() {
            if f.region >= file.regions.len() {
                return Err(bad(format!(
                    "funnel {i} names region {} of {}",
                    f.region,
                    file.regions.len()
                )));
            }
            if !f.q.is_finite()
                || !f.reward.is_finite()
                || f.q_greedy.is_some_and(|v| !v.is_finite())
                || f.q_retries.iter().any(|v| !v.is_finite())
            {
                return Err(bad(format!(
                    "funnel {i} has a non-finite q, q_greedy, q_retries or reward"
                )));
            }
            if !seen.insert((f.region, f.skill)) {
                return Err(bad(format!(
                    "funnel {i} repeats (region {}, skill {})",
                    f.region, f.skill
                )));
            }
        }
        let mut model = Self {
            config,
            layout: file.layout,
            regions: file.regions,
            funnels: file.funnels,
            experiences_seen: file.experiences_seen,
            by_skill: Vec::new(),
            region_skills: Vec::new(),
        };
        model.rebuild_index();
        Ok(model)
    }
}

/// Draws a skill from `softmax(Q / temperature)` over `values` with one uniform draw from
/// `rng` (none if `values` is empty); if the largest value is not finite, the first skill.
pub fn softmax_draw<R: Rng + ?Sized>(
    values: &[(SkillId, f64)],
    temperature: f64,
    rng: &mut R,
) -> Option<SkillId> {
    let max = values
        .iter()
        .map(|&(_, v)| v)
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return values.first().map(|&(s, _)| s);
    }
    let total: f64 = values
        .iter()
        .map(|&(_, v)| ((v - max) / temperature).exp())
        .sum();
    let mut u = rng.random::<f64>() * total;
    for &(s, v) in values {
        u -= ((v - max) / temperature).exp();
        if u <= 0.0 {
            return Some(s);
        }
    }
    values.last().map(|&(s, _)| s)
}

/// The skill of the largest value (ties: the first), `None` if there are none.
pub(crate) fn best_skill(values: &[(SkillId, f64)]) -> Option<SkillId> {
    let mut best: Option<(SkillId, f64)> = None;
    for &(s, v) in values {
        if best.is_none_or(|(_, b)| v > b) {
            best = Some((s, v));
        }
    }
    best.map(|(s, _)| s)
}

/// The index of the largest entry (ties: the first; 0 when `v` is empty).
pub(crate) fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

/// The lowest possible value, the worst reward seen (or 0) received forever:
/// `min(0, min_t r_t) / (1 - gamma)`.
fn value_floor(experiences: &[Experience], gamma: f64) -> f64 {
    let r_min = experiences.iter().map(|e| e.reward).fold(0.0f64, f64::min);
    r_min / (1.0 - gamma)
}

/// Per experience, whether the next one continues its episode: it is not terminal and the
/// next experience starts where it ended.
fn continues(experiences: &[Experience]) -> Vec<bool> {
    experiences
        .iter()
        .zip(experiences.iter().skip(1).map(Some).chain([None]))
        .map(|(e, next)| e.terminal.is_none() && next.is_some_and(|n| n.z == e.z_next))
        .collect()
}
