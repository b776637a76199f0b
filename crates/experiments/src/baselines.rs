//! `runs/NAME/baselines.csv`: the baselines a roboticist would write instead of learning,
//! evaluated on a run's evaluation episodes (the same environment seeds as its demonstration
//! baseline and checkpoints).
//!
//! This crate writes the demonstration with retries (`demo_retry`, [`recovery::RetryRule`]
//! with 2 retries within three times the task's action noise); the Python benchmark
//! (`funnels.bench`) writes the same file with the scripted expert (`expert`) as well.
//! `write_summary` turns every policy of the file into one row at checkpoint 0.

use std::collections::BTreeMap;
use std::path::Path;

use recovery::{Evaluation, RetryRule, Trainer, environment_seed};
use sim_mujoco::Robot;

use crate::protocol::{ProtocolError, io_at};
use crate::task::{EnvError, OnRobot, RobotKind, Task, TaskEnv, TaskError};

/// The file's name in a run folder.
pub const BASELINES: &str = "baselines.csv";

/// Its header (as `funnels.bench` writes it).
pub const HEADER: &str = "policy,episode,env_seed,success,duration_s,skills";

/// The `summary.csv` policy of the demonstration with retries.
pub const DEMO_RETRY: &str = "demo_retry";

/// The retry rule for `task`: 2 retries within three times its action noise (3 cm at the
/// paper's 1 cm); a noise-free task gets 0.5 cm.
pub fn retry_rule(task: &Task) -> RetryRule {
    RetryRule {
        retries: 2,
        tolerance: (3.0 * task.noise_sigma_cm()).max(0.5),
    }
}

/// Runs the demonstration with retries on the trainer's evaluation episodes.
struct RetryBaseline<'a> {
    trainer: &'a Trainer,
    rule: RetryRule,
}

impl OnRobot for RetryBaseline<'_> {
    type Output = Result<Evaluation, ProtocolError>;
    fn run<R: Robot>(
        self,
        make: &(dyn Fn() -> Result<TaskEnv<R>, TaskError> + Sync),
    ) -> Self::Output {
        let factory = || make().map_err(EnvError::from);
        self.trainer
            .evaluate_retry_baseline(&factory, self.rule)
            .map_err(|source| ProtocolError::Trainer {
                cell: String::from("retry baseline"),
                source,
            })
    }
}

/// Evaluates the demonstration with retries for the finished run `trainer` of `task` and
/// writes `cdir/baselines.csv` (atomically).
pub fn write_baselines(
    trainer: &Trainer,
    task: &Task,
    robot: RobotKind,
    cdir: &Path,
) -> Result<(), ProtocolError> {
    let job = RetryBaseline {
        trainer,
        rule: retry_rule(task),
    };
    let evaluation = task.on_robot(robot, job)?;
    let seed = trainer.config().params().seed;
    let mut s = format!("{HEADER}\n");
    for r in &evaluation.episodes {
        s.push_str(&format!(
            "{DEMO_RETRY},{},{},{},{:.3},{}\n",
            r.episode,
            environment_seed(seed, r.phase, r.episode),
            r.success(),
            r.duration,
            r.skills.len()
        ));
    }
    crate::log::write_atomic(&cdir.join(BASELINES), &s)
        .map_err(|e| ProtocolError::File(crate::error_chain(&e)))
}

/// One policy's episodes in `baselines.csv`: success and duration (s), by episode.
pub type BaselineEpisodes = BTreeMap<usize, (bool, f64)>;

/// Reads `cdir/baselines.csv` if there is one: each policy's episodes. Errors name the file
/// and line.
pub fn read_baselines(cdir: &Path) -> Result<BTreeMap<String, BaselineEpisodes>, ProtocolError> {
    let path = cdir.join(BASELINES);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(BTreeMap::new()),
        Err(e) => return Err(io_at(&path, e)),
    };
    let bad = |line: usize, what: String| {
        ProtocolError::File(format!("{}:{line}: {what}", path.display()))
    };
    let mut lines = text.lines();
    if lines.next() != Some(HEADER) {
        return Err(bad(1, format!("expected the header `{HEADER}`")));
    }
    let mut out: BTreeMap<String, BaselineEpisodes> = BTreeMap::new();
    for (i, l) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let line = i + 2;
        let f: Vec<&str> = l.split(',').collect();
        let [policy, episode, _seed, success, duration, _skills] = f[..] else {
            return Err(bad(line, format!("expected 6 fields, found {}", f.len())));
        };
        let episode = episode
            .parse()
            .map_err(|_| bad(line, format!("episode `{episode}` is not a count")))?;
        let success = match success {
            "true" => true,
            "false" => false,
            s => return Err(bad(line, format!("success `{s}` is not true or false"))),
        };
        let duration = duration
            .parse::<f64>()
            .ok()
            .filter(|d| d.is_finite() && *d >= 0.0)
            .ok_or_else(|| bad(line, format!("duration_s `{duration}` is not a time")))?;
        let episodes = out.entry(policy.to_string()).or_default();
        if episodes.insert(episode, (success, duration)).is_some() {
            return Err(bad(
                line,
                format!("{policy} episode {episode} appears twice"),
            ));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!(
            "experiments-baselines-{}-{name}",
            std::process::id()
        ));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_missing_file_has_no_baselines_and_a_good_one_reads_by_policy() {
        let d = dir("good");
        let _ = std::fs::remove_file(d.join(BASELINES));
        assert!(read_baselines(&d).unwrap().is_empty());
        let text = format!(
            "{HEADER}\ndemo_retry,1,7,false,30.000,9\ndemo_retry,0,5,true,20.500,4\nexpert,0,5,true,1.100,0\n"
        );
        std::fs::write(d.join(BASELINES), text).unwrap();
        let b = read_baselines(&d).unwrap();
        assert_eq!(b.keys().collect::<Vec<_>>(), ["demo_retry", "expert"]);
        assert_eq!(b["demo_retry"][&0], (true, 20.5));
        assert_eq!(b["demo_retry"][&1], (false, 30.0));
    }

    #[test]
    fn a_bad_line_is_refused_naming_the_file_line_and_field() {
        let d = dir("bad");
        for (body, says) in [
            ("demo_retry,0,5,yes,1.0,3", ":2: success `yes`"),
            ("demo_retry,x,5,true,1.0,3", ":2: episode `x`"),
            ("demo_retry,0,5,true,NaN,3", ":2: duration_s `NaN`"),
            ("demo_retry,0,5,true,1.0", ":2: expected 6 fields, found 5"),
            (
                "demo_retry,0,5,true,1.0,3\ndemo_retry,0,5,true,1.0,3",
                ":3: demo_retry episode 0 appears twice",
            ),
        ] {
            std::fs::write(d.join(BASELINES), format!("{HEADER}\n{body}\n")).unwrap();
            let e = read_baselines(&d).unwrap_err().to_string();
            assert!(e.contains(BASELINES) && e.contains(says), "{body}: {e}");
        }
        std::fs::write(d.join(BASELINES), "policy,episode\n").unwrap();
        let e = read_baselines(&d).unwrap_err().to_string();
        assert!(e.contains(":1: expected the header"), "{e}");
    }
}
