//! The training and evaluation loop, generic over [`SkillEnvironment`].

use std::sync::Arc;

use funnel_core::{
    Experience, FitReport, FunnelModel, QueryScratch, Skill, SkillEnvironment, StateLayout,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::episode::{Generation, PolicyEpisode, Selection, run_policy};
use crate::error::{parse_error, ser_error};
use crate::formats::{RUN_FORMAT_VERSION, StoredParams, upgrade_params};
use crate::heuristic::CandidateReport;
use crate::seed::episode_streams;
use crate::{
    EpisodeHook, EpisodeRecord, EpisodeSlot, Phase, RecoveryError, RetryRule, RobotCost,
    SkillLibrary, SkillOrigin, SuccessorGraph, TrainerConfig, run_demonstration,
    run_demonstration_with_retries,
};

/// The next unit of work of a run, in the order they happen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Step {
    /// Exploration episode `episode`: the demonstrated sequence.
    Explore {
        /// Index of the episode.
        episode: usize,
    },
    /// Learn the initial model from the exploration data.
    FitInitialModel,
    /// Evaluate the demonstrated sequence on the evaluation episodes (the baseline).
    EvaluateDemonstration,
    /// Evaluate the frozen policy at checkpoint `checkpoint`.
    Evaluate {
        /// Index of the checkpoint (0 = the initial model).
        checkpoint: usize,
    },
    /// Training episode `episode`, then a model update.
    Train {
        /// Index of the episode.
        episode: usize,
    },
    /// The run is complete.
    Done,
}

/// The episodes of one frozen evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// One record per evaluation episode, by episode index.
    pub episodes: Vec<EpisodeRecord>,
}

impl Evaluation {
    /// Number of episodes that reached the goal.
    pub fn successes(&self) -> usize {
        self.episodes.iter().filter(|e| e.success()).count()
    }

    /// Fraction of episodes that reached the goal.
    pub fn success_rate(&self) -> f64 {
        if self.episodes.is_empty() {
            0.0
        } else {
            self.successes() as f64 / self.episodes.len() as f64
        }
    }

    /// Mean return (sum of rewards) per episode.
    pub fn mean_return(&self) -> f64 {
        mean(self.episodes.iter().map(|e| e.total_reward))
    }

    /// Mean duration per episode, seconds.
    pub fn mean_duration(&self) -> f64 {
        mean(self.episodes.iter().map(|e| e.duration))
    }

    /// Number of episodes the environment ended with an error.
    pub fn environment_errors(&self) -> usize {
        self.episodes
            .iter()
            .filter(|e| matches!(e.end, crate::EpisodeEnd::EnvironmentError { .. }))
            .count()
    }
}

fn mean(it: impl Iterator<Item = f64>) -> f64 {
    let (mut n, mut s) = (0usize, 0.0);
    for v in it {
        n += 1;
        s += v;
    }
    if n == 0 { 0.0 } else { s / n as f64 }
}

/// A frozen evaluation of the policy during training.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Index of the checkpoint (0 = right after the initial model).
    pub index: usize,
    /// Training episodes done before it.
    pub training_episodes: usize,
    /// Skills in the library at that point (demonstrated + generated).
    pub skills: usize,
    /// Regions of the model fitted by that point.
    pub regions: usize,
    /// The evaluation of the model the checkpoint deployed.
    pub evaluation: Evaluation,
    /// The validation of the model fitted by that point
    /// ([`crate::TrainerParams::validation_episodes`]); `None` without validation.
    #[serde(default)]
    pub validation: Option<Evaluation>,
    /// The checkpoint whose fitted model this one deployed (and evaluated); `None` in runs
    /// without validation, which deploy their own.
    #[serde(default)]
    pub deployed: Option<usize>,
}

impl Checkpoint {
    /// The checkpoint whose fitted model this one deployed: an earlier one when validation
    /// kept that model, else this one.
    pub fn deployed_checkpoint(&self) -> usize {
        self.deployed.unwrap_or(self.index)
    }
}

/// What a run reports while it progresses.
#[derive(Debug)]
#[non_exhaustive]
pub enum Event<'a> {
    /// A step is about to run.
    StepStarted {
        /// The step.
        step: Step,
    },
    /// An episode finished. Exploration and training episodes are reported as they end, and
    /// so are validation and evaluation episodes on a rayon pool of one thread (the Python
    /// package's); on a larger pool they run in parallel and are reported in episode order
    /// once their validation or evaluation is complete. All come before their
    /// [`Event::CheckpointEvaluated`] / [`Event::DemonstrationEvaluated`].
    EpisodeFinished {
        /// Its record.
        record: &'a EpisodeRecord,
    },
    /// The heuristic generated a skill during a training episode (reported after the episode,
    /// before the model update, with the graph and model it was generated from).
    SkillGenerated {
        /// The new skill.
        skill: &'a Skill,
        /// Where it came from (always a [`crate::SkillOrigin::Recovery`]).
        origin: &'a SkillOrigin,
        /// The candidates it was chosen from.
        report: &'a CandidateReport,
        /// The successor graph in use when it was generated.
        graph: &'a SuccessorGraph,
        /// The model in use when it was generated.
        model: &'a FunnelModel,
    },
    /// The model was fitted (initial) or updated (after a training episode).
    ModelUpdated {
        /// What the update did.
        report: &'a FitReport,
        /// The new model.
        model: &'a FunnelModel,
        /// The new successor graph.
        graph: &'a SuccessorGraph,
    },
    /// A checkpoint was evaluated.
    CheckpointEvaluated {
        /// The checkpoint.
        checkpoint: &'a Checkpoint,
        /// What the robot executed up to it ([`Trainer::robot_cost`]).
        cost: RobotCost,
    },
    /// The demonstrated sequence was evaluated.
    DemonstrationEvaluated {
        /// The evaluation.
        evaluation: &'a Evaluation,
    },
}

/// Receives a run's [`Event`]s (progress bars, logs, checks in tests).
pub trait Observer {
    /// Called for every event, on the thread that calls [`Trainer::step`].
    fn observe(&mut self, event: &Event<'_>);
}

impl<F: FnMut(&Event<'_>)> Observer for F {
    fn observe(&mut self, event: &Event<'_>) {
        self(event)
    }
}

/// An observer that ignores everything.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoObserver;

impl Observer for NoObserver {
    fn observe(&mut self, _: &Event<'_>) {}
}

/// A run of the framework: exploration with the demonstration, the initial model, training
/// episodes with skill generation, and frozen evaluations at the checkpoints.
///
/// The trainer is plain data plus the model; environments are passed in. Every random draw
/// comes from a stream seeded by (run seed, phase, episode), so a run gives the same result
/// on any number of threads, and [`Trainer::save`] / [`Trainer::load`] after any step resume
/// it with identical results.
#[derive(Clone, Debug)]
pub struct Trainer {
    config: TrainerConfig,
    library: SkillLibrary,
    layout: Option<StateLayout>,
    experiences: Vec<Experience>,
    model: Option<FunnelModel>,
    graph: Option<SuccessorGraph>,
    exploration: Vec<EpisodeRecord>,
    training: Vec<EpisodeRecord>,
    checkpoints: Vec<Checkpoint>,
    demonstration: Option<Evaluation>,
    /// With validation, the model the last checkpoint deployed.
    deployed: Option<FunnelModel>,
}

#[derive(Serialize, Deserialize)]
struct RunFile {
    format_version: u32,
    params: StoredParams,
    layout: Option<StateLayout>,
    library: SkillLibrary,
    experiences: Vec<Experience>,
    model: Option<String>,
    exploration: Vec<EpisodeRecord>,
    training: Vec<EpisodeRecord>,
    checkpoints: Vec<Checkpoint>,
    demonstration: Option<Evaluation>,
    #[serde(default)]
    deployed: Option<String>,
}

fn internal(reason: &str) -> RecoveryError {
    RecoveryError::Invalid {
        what: "run state",
        reason: reason.into(),
    }
}

impl Trainer {
    /// A new run of `demonstration` (skill `k` with id `k` and origin `Demonstration { index:
    /// k }`).
    pub fn new(config: TrainerConfig, demonstration: Vec<Skill>) -> Result<Self, RecoveryError> {
        Ok(Self {
            config,
            library: SkillLibrary::from_demonstration(demonstration)?,
            layout: None,
            experiences: Vec::new(),
            model: None,
            graph: None,
            exploration: Vec::new(),
            training: Vec::new(),
            checkpoints: Vec::new(),
            demonstration: None,
            deployed: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TrainerConfig {
        &self.config
    }

    /// The skill library (demonstrated and generated skills).
    pub fn library(&self) -> &SkillLibrary {
        &self.library
    }

    /// Every experience so far (exploration and training; never evaluation).
    pub fn experiences(&self) -> &[Experience] {
        &self.experiences
    }

    /// The current model, once fitted: the one training goes on with.
    pub fn model(&self) -> Option<&FunnelModel> {
        self.model.as_ref()
    }

    /// The model to run the robot with once the run is done: with validation, the model the
    /// last checkpoint deployed (the fitted model of [`Checkpoint::deployed_checkpoint`],
    /// which training episodes after that checkpoint do not change); without, the current
    /// model, which a finished run's last checkpoint fitted. `None` before the first
    /// checkpoint.
    pub fn deployed_model(&self) -> Option<&FunnelModel> {
        if self.checkpoints.is_empty() {
            return None;
        }
        self.deployed.as_ref().or(self.model.as_ref())
    }

    /// The current successor graph, once the model is fitted.
    pub fn graph(&self) -> Option<&SuccessorGraph> {
        self.graph.as_ref()
    }

    /// Records of the exploration episodes.
    pub fn exploration(&self) -> &[EpisodeRecord] {
        &self.exploration
    }

    /// Records of the training episodes.
    pub fn training(&self) -> &[EpisodeRecord] {
        &self.training
    }

    /// The checkpoints evaluated so far.
    pub fn checkpoints(&self) -> &[Checkpoint] {
        &self.checkpoints
    }

    /// The demonstration baseline, once evaluated.
    pub fn demonstration_baseline(&self) -> Option<&Evaluation> {
        self.demonstration.as_ref()
    }

    /// The success curve: (training episodes, success rate) per checkpoint.
    pub fn success_curve(&self) -> Vec<(usize, f64)> {
        self.checkpoints
            .iter()
            .map(|c| (c.training_episodes, c.evaluation.success_rate()))
            .collect()
    }

    /// What [`Trainer::step`] will do next.
    pub fn next_step(&self) -> Step {
        let p = self.config.params();
        if self.exploration.len() < p.exploration_episodes {
            return Step::Explore {
                episode: self.exploration.len(),
            };
        }
        if self.model.is_none() {
            return Step::FitInitialModel;
        }
        if p.evaluate_demonstration && self.demonstration.is_none() {
            return Step::EvaluateDemonstration;
        }
        if self.checkpoints.len() < self.config.checkpoints_after(self.training.len()) {
            return Step::Evaluate {
                checkpoint: self.checkpoints.len(),
            };
        }
        if self.training.len() < p.training_episodes {
            return Step::Train {
                episode: self.training.len(),
            };
        }
        Step::Done
    }

    fn check_layout(&mut self, layout: StateLayout) -> Result<(), RecoveryError> {
        match self.layout {
            None => {
                if layout.pose != self.library.pose_dim() {
                    return Err(RecoveryError::InvalidDemonstration {
                        index: 0,
                        reason: format!(
                            "goals have {} entries, the environment's pose has {}",
                            self.library.pose_dim(),
                            layout.pose
                        ),
                    });
                }
                self.layout = Some(layout);
                Ok(())
            }
            Some(l) if l == layout => Ok(()),
            Some(l) => Err(internal(&format!(
                "the environment's layout {layout:?} differs from the run's {l:?}"
            ))),
        }
    }

    /// Runs the whole remaining run with one environment from `factory` for the sequential
    /// phases, and one per worker for the evaluations.
    ///
    /// # Errors
    /// As [`Trainer::step`], and [`RecoveryError::Factory`] if the factory fails.
    pub fn run<E, F, O>(&mut self, factory: &F, observer: &mut O) -> Result<(), RecoveryError>
    where
        E: SkillEnvironment,
        F: Fn() -> Result<E, E::Error> + Sync,
        O: Observer + ?Sized,
    {
        let mut env = factory().map_err(factory_error)?;
        while self.next_step() != Step::Done {
            self.step(&mut env, factory, observer)?;
        }
        Ok(())
    }

    /// Runs the next unit of work (see [`Trainer::next_step`]) and returns what it was.
    ///
    /// Exploration and training episodes run on `env`; evaluations run in parallel on the
    /// current rayon pool with one environment per worker from `factory`.
    ///
    /// # Errors
    /// A model that cannot be fitted or updated, an environment whose layout does not
    /// match the demonstration, or a factory that cannot build an evaluation worker's
    /// environment ([`RecoveryError::Factory`]). An environment error inside an episode is not an error: it
    /// ends that episode as a recorded failure. After an error the trainer is unchanged.
    pub fn step<E, F, O>(
        &mut self,
        env: &mut E,
        factory: &F,
        observer: &mut O,
    ) -> Result<Step, RecoveryError>
    where
        E: SkillEnvironment,
        F: Fn() -> Result<E, E::Error> + Sync,
        O: Observer + ?Sized,
    {
        let step = self.next_step();
        if step == Step::Done {
            return Ok(step);
        }
        self.check_layout(env.layout())?;
        observer.observe(&Event::StepStarted { step });
        let seed = self.config.seed;
        match step {
            Step::Explore { episode } => {
                let (env_seed, _) = episode_streams(seed, Phase::Exploration, episode);
                let record = run_demonstration(
                    env,
                    self.library.demonstration(),
                    Phase::Exploration,
                    episode,
                    env_seed,
                    &mut self.experiences,
                    &mut (),
                )?;
                observer.observe(&Event::EpisodeFinished { record: &record });
                self.exploration.push(record);
            }
            Step::FitInitialModel => {
                if self.experiences.is_empty() {
                    return Err(RecoveryError::NoExperiences);
                }
                let (model, report) = FunnelModel::fit(&self.experiences, self.config.funnel())?;
                let graph = SuccessorGraph::build(&model, &self.experiences, &self.config)?;
                self.install_model(model, graph, &report, observer);
            }
            Step::EvaluateDemonstration => {
                let evaluation = self.evaluate(
                    factory,
                    Phase::DemoBaseline,
                    Frozen::Demonstration(RetryRule::NONE),
                    self.config.evaluation_episodes,
                    observer,
                )?;
                observer.observe(&Event::DemonstrationEvaluated {
                    evaluation: &evaluation,
                });
                self.demonstration = Some(evaluation);
            }
            Step::Evaluate { checkpoint } => self.checkpoint(factory, checkpoint, observer)?,
            Step::Train { episode } => self.train(env, episode, observer)?,
            Step::Done => {}
        }
        Ok(step)
    }

    /// Checkpoint `checkpoint`: with validation, validates the fitted model and chooses the
    /// model to deploy ([`Trainer::keeps`]); evaluates the deployed model.
    fn checkpoint<E, F, O>(
        &mut self,
        factory: &F,
        checkpoint: usize,
        observer: &mut O,
    ) -> Result<(), RecoveryError>
    where
        E: SkillEnvironment,
        F: Fn() -> Result<E, E::Error> + Sync,
        O: Observer + ?Sized,
    {
        let fitted = self.model.as_ref().ok_or_else(|| internal("no model"))?;
        let regions = fitted.regions().len();
        let count = self.config.validation_episodes;
        let validation = if count == 0 {
            None
        } else {
            let phase = Phase::Validation { checkpoint };
            Some(self.evaluate(factory, phase, Frozen::Model(fitted), count, observer)?)
        };
        let kept = validation.as_ref().and_then(|v| self.keeps(v));
        let (deployed, model) = match (kept, &self.deployed) {
            (Some(j), Some(m)) => (j, m),
            (Some(_), None) => return Err(internal("a kept model that was not stored")),
            (None, _) => (checkpoint, fitted),
        };
        let phase = Phase::Evaluation { checkpoint };
        let count = self.config.evaluation_episodes;
        let evaluation = self.evaluate(factory, phase, Frozen::Model(model), count, observer)?;
        let newly_deployed = (validation.is_some() && kept.is_none()).then(|| fitted.clone());
        let c = Checkpoint {
            index: checkpoint,
            training_episodes: self.config.checkpoint_episodes(checkpoint),
            skills: self.library.len(),
            regions,
            evaluation,
            deployed: validation.is_some().then_some(deployed),
            validation,
        };
        self.checkpoints.push(c);
        let cost = self.robot_cost(checkpoint).unwrap_or_default();
        if let Some(c) = self.checkpoints.last() {
            observer.observe(&Event::CheckpointEvaluated {
                checkpoint: c,
                cost,
            });
        }
        if newly_deployed.is_some() {
            self.deployed = newly_deployed;
        }
        Ok(())
    }

    /// The checkpoint whose model stays deployed after `validation` of the newly fitted one:
    /// the model deployed so far when it succeeded in more validation episodes than the new
    /// one, else `None` (the new one is deployed; ties go to the model with more experience).
    fn keeps(&self, validation: &Evaluation) -> Option<usize> {
        let last = self.checkpoints.last()?;
        let j = last.deployed_checkpoint();
        let incumbent = self.checkpoints.get(j)?.validation.as_ref()?;
        (incumbent.successes() > validation.successes()).then_some(j)
    }

    /// Training episode `episode`, then the model and graph updated with its experiences.
    /// After an error the trainer is unchanged.
    fn train<E, O>(
        &mut self,
        env: &mut E,
        episode: usize,
        observer: &mut O,
    ) -> Result<(), RecoveryError>
    where
        E: SkillEnvironment,
        O: Observer + ?Sized,
    {
        let skills_before = self.library.len();
        let (record, experiences, reports) = match self.training_episode(env, episode) {
            Ok(done) => done,
            Err(e) => {
                self.library.truncate(skills_before);
                return Err(e);
            }
        };
        self.report_generated(&record, &reports, observer);
        observer.observe(&Event::EpisodeFinished { record: &record });
        self.learn(record, experiences, skills_before, observer)
    }

    /// Runs training episode `episode` (adding its generated skills to the library): its
    /// record, experiences and the reports of the proposals that became skills.
    fn training_episode<E: SkillEnvironment>(
        &mut self,
        env: &mut E,
        episode: usize,
    ) -> Result<(EpisodeRecord, Vec<Experience>, Vec<CandidateReport>), RecoveryError> {
        let (Some(model), Some(graph)) = (self.model.as_ref(), self.graph.as_ref()) else {
            return Err(internal("training before the model was fitted"));
        };
        let cfg = &self.config;
        let (env_seed, mut rng) = episode_streams(cfg.seed, Phase::Training, episode);
        let mut experiences = Vec::new();
        let mut reports = Vec::new();
        let mut scratch = QueryScratch::default();
        let ep = PolicyEpisode {
            model,
            generation: Some(Generation {
                graph,
                p_gen: cfg.p_gen,
                reuse_radius: cfg.reuse_radius,
                reports: &mut reports,
            }),
            selection: Selection::Softmax,
            max_steps: cfg.max_steps,
            phase: Phase::Training,
            episode,
            env_seed,
        };
        let library = &mut self.library;
        let record = run_policy(
            env,
            ep,
            library,
            &mut rng,
            &mut scratch,
            &mut experiences,
            &mut (),
        )?;
        Ok((record, experiences, reports))
    }

    /// Shows `observer` every skill `record` generated, with its proposal's report.
    fn report_generated<O: Observer + ?Sized>(
        &self,
        record: &EpisodeRecord,
        reports: &[CandidateReport],
        observer: &mut O,
    ) {
        // A trained episode had a model and graph: `training_episode` checked them.
        let (Some(model), Some(graph)) = (self.model.as_ref(), self.graph.as_ref()) else {
            return;
        };
        for (id, report) in record.generated.iter().zip(reports) {
            if let (Some(skill), Some(origin)) = (self.library.get(*id), self.library.origin(*id)) {
                observer.observe(&Event::SkillGenerated {
                    skill,
                    origin,
                    report,
                    graph,
                    model,
                });
            }
        }
    }

    /// Adds a training episode's experiences and updates the model and graph with them;
    /// on an error, undoes that and drops the skills added since the library had
    /// `skills_before`.
    fn learn<O: Observer + ?Sized>(
        &mut self,
        record: EpisodeRecord,
        experiences: Vec<Experience>,
        skills_before: usize,
        observer: &mut O,
    ) -> Result<(), RecoveryError> {
        let Some(mut model) = self.model.clone() else {
            return Err(internal("training before the model was fitted"));
        };
        let before = self.experiences.len();
        self.experiences.extend(experiences);
        let updated = model.update(&self.experiences).and_then(|report| {
            SuccessorGraph::build(&model, &self.experiences, &self.config).map(|g| (report, g))
        });
        match updated {
            Ok((report, graph)) => {
                self.install_model(model, graph, &report, observer);
                self.training.push(record);
                Ok(())
            }
            Err(e) => {
                self.experiences.truncate(before);
                self.library.truncate(skills_before);
                Err(e.into())
            }
        }
    }

    /// Reports a newly fitted or updated model and its graph, then makes them the run's.
    fn install_model<O: Observer + ?Sized>(
        &mut self,
        model: FunnelModel,
        graph: SuccessorGraph,
        report: &FitReport,
        observer: &mut O,
    ) {
        observer.observe(&Event::ModelUpdated {
            report,
            model: &model,
            graph: &graph,
        });
        self.model = Some(model);
        self.graph = Some(graph);
    }

    /// The frozen evaluation of `policy` on episodes `0..count` of `phase`, each shown to
    /// `observer` as [`Event::EpisodeFinished`]: as it ends when the rayon pool has one
    /// thread (the episodes then run one after another here, as the Python package runs
    /// them), else in episode order once all have run in parallel.
    fn evaluate<E, F, O>(
        &self,
        factory: &F,
        phase: Phase,
        policy: Frozen<'_>,
        count: usize,
        observer: &mut O,
    ) -> Result<Evaluation, RecoveryError>
    where
        E: SkillEnvironment,
        F: Fn() -> Result<E, E::Error> + Sync,
        O: Observer + ?Sized,
    {
        let run = EvaluationRun {
            policy,
            seed: self.config.seed,
            config: &self.config,
            phase,
        };
        if rayon::current_num_threads() == 1 {
            let mut env = factory().map_err(factory_error)?;
            let (mut library, mut scratch) = (self.library.clone(), QueryScratch::default());
            let mut episodes = Vec::with_capacity(count);
            for e in 0..count {
                let record =
                    evaluation_episode(&mut env, &run, &mut library, e, &mut scratch, &mut ())?;
                observer.observe(&Event::EpisodeFinished { record: &record });
                episodes.push(record);
            }
            return Ok(Evaluation { episodes });
        }
        let episodes = (0..count)
            .into_par_iter()
            .map_init(
                || {
                    // A worker whose factory failed reports the one error for each of its
                    // episodes.
                    let env = factory().map_err(Arc::new);
                    (env, self.library.clone(), QueryScratch::default())
                },
                |(env, library, scratch), e| {
                    let env = env.as_mut().map_err(|err| factory_error(Arc::clone(err)))?;
                    evaluation_episode(env, &run, library, e, scratch, &mut ())
                },
            )
            .collect::<Result<Vec<_>, _>>()?;
        for record in &episodes {
            observer.observe(&Event::EpisodeFinished { record });
        }
        Ok(Evaluation { episodes })
    }

    /// The demonstration with `rule`'s retries ([`RetryRule`]) on this run's evaluation
    /// episodes: the same environment seeds as the demonstration baseline and every
    /// checkpoint's evaluation, in parallel as they run. Nothing in the trainer changes.
    ///
    /// # Errors
    /// An invalid rule ([`RecoveryError::InvalidParam`]) or a factory that cannot build a
    /// worker's environment ([`RecoveryError::Factory`]).
    pub fn evaluate_retry_baseline<E, F>(
        &self,
        factory: &F,
        rule: RetryRule,
    ) -> Result<Evaluation, RecoveryError>
    where
        E: SkillEnvironment,
        F: Fn() -> Result<E, E::Error> + Sync,
    {
        let rule = Frozen::Demonstration(rule.check()?);
        let count = self.config.evaluation_episodes;
        self.evaluate(factory, Phase::DemoBaseline, rule, count, &mut NoObserver)
    }

    /// Runs evaluation episode `episode` of checkpoint `checkpoint` again, exactly as the
    /// trainer ran it (same environment seed, the deployed [`funnel_core::GreedyPolicy`]),
    /// with `model` frozen (the checkpoint's, or another, e.g. with other greedy values) and
    /// the skills of `library`; episode indices beyond the run's `evaluation_episodes` are
    /// fresh episodes of the same stream. `hook` sees every step.
    ///
    /// # Errors
    /// [`RecoveryError::Hook`] when the hook fails, or a model that selects no skill or a
    /// skill the library lacks ([`RecoveryError::Invalid`]).
    pub fn replay_evaluation<E, H>(
        &self,
        env: &mut E,
        model: &FunnelModel,
        library: &mut SkillLibrary,
        checkpoint: usize,
        episode: usize,
        hook: &mut H,
    ) -> Result<EpisodeRecord, RecoveryError>
    where
        E: SkillEnvironment,
        H: EpisodeHook<E> + ?Sized,
    {
        let run = EvaluationRun {
            policy: Frozen::Model(model),
            seed: self.config.seed,
            config: &self.config,
            phase: Phase::Evaluation { checkpoint },
        };
        let mut scratch = QueryScratch::default();
        evaluation_episode(env, &run, library, episode, &mut scratch, hook)
    }

    /// Units of work done so far, counted as [`TrainerConfig::total_steps`] counts them.
    pub fn steps_done(&self) -> usize {
        self.exploration.len()
            + usize::from(self.model.is_some())
            + usize::from(self.demonstration.is_some())
            + self.checkpoints.len()
            + self.training.len()
    }

    /// The whole run state as RON text: configuration, library, experiences, model and all
    /// records. [`Trainer::load`] resumes from it with identical results.
    pub fn save(&self) -> Result<String, RecoveryError> {
        let model = self.model.as_ref().map(FunnelModel::to_ron).transpose()?;
        let deployed = self
            .deployed
            .as_ref()
            .map(FunnelModel::to_ron)
            .transpose()?;
        let file = RunFile {
            format_version: RUN_FORMAT_VERSION,
            params: StoredParams::current(self.config.params().clone()),
            layout: self.layout,
            library: self.library.clone(),
            experiences: self.experiences.clone(),
            model,
            exploration: self.exploration.clone(),
            training: self.training.clone(),
            checkpoints: self.checkpoints.clone(),
            demonstration: self.demonstration.clone(),
            deployed,
        };
        ron::ser::to_string_pretty(&file, ron::ser::PrettyConfig::default())
            .map_err(|e| ser_error("run state", e))
    }

    /// Loads a run written by [`Trainer::save`]; everything is validated and the successor
    /// graph is recomputed from the model and the experiences.
    pub fn load(text: &str) -> Result<Self, RecoveryError> {
        let file: RunFile = ron::from_str(text).map_err(|e| parse_error("run state", e))?;
        let v = file.format_version;
        if !(1..=RUN_FORMAT_VERSION).contains(&v) {
            return Err(internal(&format!(
                "format version {v}, this build reads 1 to {RUN_FORMAT_VERSION}: \
                 written by a newer build, read it with that build"
            )));
        }
        let config = upgrade_params(file.params, v)
            .map_err(|e| internal(&e))?
            .check()?;
        file.library.validate()?;
        if file.exploration.len() > config.exploration_episodes
            || file.training.len() > config.training_episodes
            || file.checkpoints.len() > config.checkpoints()
        {
            return Err(internal("more episodes or checkpoints than configured"));
        }
        let model = run_model(file.model.as_deref(), file.layout, &file.library)?;
        let deployed = run_model(file.deployed.as_deref(), file.layout, &file.library)?;
        check_deployed(&config, &file.checkpoints, deployed.is_some())?;
        if let Some(layout) = file.layout {
            funnel_core::validate_experiences(&file.experiences, Some(layout)).or_else(
                |e| match e {
                    funnel_core::FunnelError::EmptyExperiences => Ok(layout),
                    e => Err(e),
                },
            )?;
        } else if !file.experiences.is_empty() {
            return Err(internal("experiences without a layout"));
        }
        if file
            .experiences
            .iter()
            .any(|e| file.library.get(e.skill).is_none())
        {
            return Err(internal("an experience names a skill the library lacks"));
        }
        let graph = model
            .as_ref()
            .map(|m| SuccessorGraph::build(m, &file.experiences, &config))
            .transpose()?;
        Ok(Self {
            config,
            library: file.library,
            layout: file.layout,
            experiences: file.experiences,
            model,
            graph,
            exploration: file.exploration,
            training: file.training,
            checkpoints: file.checkpoints,
            demonstration: file.demonstration,
            deployed,
        })
    }
}

/// A model of a run file, checked against its layout and library.
fn run_model(
    text: Option<&str>,
    layout: Option<StateLayout>,
    library: &SkillLibrary,
) -> Result<Option<FunnelModel>, RecoveryError> {
    let Some(text) = text else { return Ok(None) };
    let m = FunnelModel::from_ron(text)?;
    if Some(m.layout()) != layout {
        return Err(internal("the model's layout differs from the run's"));
    }
    if m.skills().any(|s| library.get(s).is_none()) {
        return Err(internal("the model names a skill the library lacks"));
    }
    Ok(Some(m))
}

/// Checks that a run stores a deployed model exactly when it has validated checkpoints, and
/// that every checkpoint was validated when the run validates and deployed its own or an
/// earlier checkpoint's model.
fn check_deployed(
    config: &TrainerConfig,
    checkpoints: &[Checkpoint],
    stored: bool,
) -> Result<(), RecoveryError> {
    let validates = config.validation_episodes > 0;
    if stored != (validates && !checkpoints.is_empty()) {
        return Err(internal(if stored {
            "a deployed model, though the run has no validated checkpoint"
        } else {
            "no deployed model, though the run has validated checkpoints"
        }));
    }
    for (i, c) in checkpoints.iter().enumerate() {
        let ok = c.index == i
            && c.deployed_checkpoint() <= i
            && c.validation.is_some() == validates
            && c.deployed.is_some() == validates;
        if !ok {
            return Err(internal(&format!(
                "checkpoint {i}: its index, validation or deployed checkpoint does not fit the run"
            )));
        }
    }
    Ok(())
}

/// The policy of a frozen evaluation.
#[derive(Clone, Copy)]
enum Frozen<'a> {
    /// The demonstrated sequence with a retry rule ([`RetryRule::NONE`]: open loop).
    Demonstration(RetryRule),
    /// The deployed policy ([`funnel_core::GreedyPolicy`]) on a model.
    Model(&'a FunnelModel),
}

/// What a frozen evaluation runs: `policy`, with the random streams of run `seed` in `phase`.
struct EvaluationRun<'a> {
    policy: Frozen<'a>,
    seed: u64,
    config: &'a TrainerConfig,
    phase: Phase,
}

/// One frozen evaluation episode.
fn evaluation_episode<E, H>(
    env: &mut E,
    run: &EvaluationRun<'_>,
    library: &mut SkillLibrary,
    episode: usize,
    scratch: &mut QueryScratch,
    hook: &mut H,
) -> Result<EpisodeRecord, RecoveryError>
where
    E: SkillEnvironment,
    H: EpisodeHook<E> + ?Sized,
{
    let mut experiences = Vec::new();
    let (env_seed, mut rng) = episode_streams(run.seed, run.phase, episode);
    let phase = run.phase;
    let model = match run.policy {
        Frozen::Demonstration(rule) => {
            let slot = EpisodeSlot {
                phase,
                episode,
                env_seed,
            };
            let demo = library.demonstration();
            return run_demonstration_with_retries(env, demo, rule, slot, &mut experiences, hook);
        }
        Frozen::Model(model) => model,
    };
    let ep = PolicyEpisode {
        model,
        generation: None,
        selection: Selection::Greedy,
        max_steps: run.config.max_steps,
        phase,
        episode,
        env_seed,
    };
    run_policy(env, ep, library, &mut rng, scratch, &mut experiences, hook)
}

/// [`RecoveryError::Factory`] with `e` as its source.
fn factory_error(e: impl std::error::Error + Send + Sync + 'static) -> RecoveryError {
    RecoveryError::Factory {
        source: Box::new(e),
    }
}
