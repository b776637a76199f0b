//! The skill library: the demonstrated skills followed by the generated recovery skills.

use funnel_core::{RecoveryRule, Skill, SkillId, SkillOrigin};
use serde::{Deserialize, Serialize};

use crate::RecoveryError;
use crate::error::{parse_error, ser_error};

/// Version of the library file format written by [`SkillLibrary::to_ron`].
pub const LIBRARY_FORMAT_VERSION: u32 = 1;

/// All skills of a run, indexed by [`SkillId`]: skill `k` is at position `k`. The demonstrated
/// skills come first (ids `0..n` in demonstration order), recovery skills are appended as the
/// heuristic generates them, each recording its source and target regions, its rule and the
/// training episode it was made in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SkillLibrary {
    pose_dim: usize,
    demonstrated: usize,
    skills: Vec<Skill>,
}

#[derive(Serialize, Deserialize)]
struct LibraryFile {
    format_version: u32,
    library: SkillLibrary,
}

impl SkillLibrary {
    /// A library holding the demonstrated sequence.
    ///
    /// # Errors
    /// [`RecoveryError::InvalidDemonstration`] if the sequence is empty, a skill's id is not
    /// its position, its origin is not `Demonstration { index }` with its position, or its
    /// goal is empty, non-finite, or of a different dimension than the first skill's.
    pub fn from_demonstration(skills: Vec<Skill>) -> Result<Self, RecoveryError> {
        let bad = |index, reason: String| RecoveryError::InvalidDemonstration { index, reason };
        let first = skills
            .first()
            .ok_or_else(|| bad(0, "the demonstration has no skills".into()))?;
        let pose_dim = first.goal.len();
        for (k, s) in skills.iter().enumerate() {
            if s.id != SkillId(k as u32) {
                return Err(bad(k, format!("id is {}, expected a{k}", s.id)));
            }
            if s.origin != (SkillOrigin::Demonstration { index: k }) {
                return Err(bad(
                    k,
                    format!(
                        "origin is {:?}, expected Demonstration {{ index: {k} }}",
                        s.origin
                    ),
                ));
            }
            if s.goal.is_empty() || s.goal.len() != pose_dim {
                return Err(bad(
                    k,
                    format!(
                        "goal has {} entries, expected {pose_dim} (> 0)",
                        s.goal.len()
                    ),
                ));
            }
            if s.goal.iter().chain(&s.gripper).any(|v| !v.is_finite()) {
                return Err(bad(k, "goal or gripper is not finite".into()));
            }
        }
        Ok(Self {
            pose_dim,
            demonstrated: skills.len(),
            skills,
        })
    }

    /// Dimension of every skill's goal (the environment's pose dimension).
    pub fn pose_dim(&self) -> usize {
        self.pose_dim
    }

    /// Number of skills.
    pub fn len(&self) -> usize {
        self.skills.len()
    }

    /// Whether the library is empty (never true for a library built from a demonstration).
    pub fn is_empty(&self) -> bool {
        self.skills.is_empty()
    }

    /// All skills, by id.
    pub fn skills(&self) -> &[Skill] {
        &self.skills
    }

    /// The skill with id `id`, if any.
    pub fn get(&self, id: SkillId) -> Option<&Skill> {
        self.skills.get(id.0 as usize)
    }

    /// The demonstrated sequence.
    pub fn demonstration(&self) -> &[Skill] {
        &self.skills[..self.demonstrated]
    }

    /// The generated recovery skills, in the order they were made.
    pub fn recoveries(&self) -> &[Skill] {
        &self.skills[self.demonstrated..]
    }

    /// The recovery skill generated from region `from` to region `to`, if any.
    pub fn recovery_between(&self, from: usize, to: usize) -> Option<SkillId> {
        self.recoveries().iter().find_map(|s| match s.origin {
            SkillOrigin::Recovery {
                from_region,
                to_region,
                ..
            } if from_region == from && to_region == to => Some(s.id),
            _ => None,
        })
    }

    /// The skill (demonstrated or generated) that moves to within `radius` of `goal` with the
    /// same gripper command: the nearest such skill, ties to the lowest id; `None` if there is
    /// none. Two straight-line skills whose goals differ by much less than the action noise
    /// behave the same, so the trainer executes the existing one instead of adding a copy
    /// (`TrainerParams::reuse_radius`).
    ///
    /// # Panics
    /// If `goal` does not have the library's pose dimension (a caller bug).
    #[track_caller]
    pub fn find_similar(&self, goal: &[f64], gripper: Option<f64>, radius: f64) -> Option<SkillId> {
        assert_eq!(
            goal.len(),
            self.pose_dim,
            "SkillLibrary::find_similar: goal has {} entries, library poses have {}",
            goal.len(),
            self.pose_dim
        );
        let mut best: Option<(f64, SkillId)> = None;
        for s in &self.skills {
            let same_gripper = match (s.gripper, gripper) {
                (None, None) => true,
                (Some(a), Some(b)) => a == b,
                _ => false,
            };
            if !same_gripper {
                continue;
            }
            let d = s
                .goal
                .iter()
                .zip(goal)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt();
            if d <= radius && best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, s.id));
            }
        }
        best.map(|(_, id)| id)
    }

    /// Appends a recovery skill and returns its id.
    ///
    /// # Panics
    /// If `goal` does not have the library's pose dimension (a caller bug).
    #[track_caller]
    pub fn add_recovery(
        &mut self,
        goal: Vec<f64>,
        gripper: Option<f64>,
        from_region: usize,
        to_region: usize,
        rule: RecoveryRule,
        episode: usize,
    ) -> SkillId {
        assert_eq!(
            goal.len(),
            self.pose_dim,
            "SkillLibrary::add_recovery: goal has {} entries, library poses have {}",
            goal.len(),
            self.pose_dim
        );
        let id = SkillId(self.skills.len() as u32);
        self.skills.push(Skill {
            id,
            goal,
            gripper,
            origin: SkillOrigin::Recovery {
                from_region,
                to_region,
                rule,
                episode,
            },
        });
        id
    }

    /// Drops every skill from `len` on (never the demonstration).
    pub(crate) fn truncate(&mut self, len: usize) {
        self.skills.truncate(len.max(self.demonstrated));
    }

    /// The library as RON text (format version [`LIBRARY_FORMAT_VERSION`]).
    pub fn to_ron(&self) -> Result<String, RecoveryError> {
        let file = LibraryFile {
            format_version: LIBRARY_FORMAT_VERSION,
            library: self.clone(),
        };
        let pretty = ron::ser::PrettyConfig::default().compact_arrays(true);
        ron::ser::to_string_pretty(&file, pretty).map_err(|e| ser_error("skill library", e))
    }

    /// Loads a library written by [`SkillLibrary::to_ron`], validating it.
    pub fn from_ron(text: &str) -> Result<Self, RecoveryError> {
        let file: LibraryFile = ron::from_str(text).map_err(|e| parse_error("skill library", e))?;
        if file.format_version != LIBRARY_FORMAT_VERSION {
            return Err(RecoveryError::Invalid {
                what: "skill library",
                reason: format!(
                    "format version {}, this build reads {LIBRARY_FORMAT_VERSION}",
                    file.format_version
                ),
            });
        }
        file.library.validate()?;
        Ok(file.library)
    }

    pub(crate) fn validate(&self) -> Result<(), RecoveryError> {
        let invalid = |reason: String| RecoveryError::Invalid {
            what: "skill library",
            reason,
        };
        if self.demonstrated > self.skills.len() {
            return Err(invalid(format!(
                "{} demonstrated skills of {}",
                self.demonstrated,
                self.skills.len()
            )));
        }
        let demo = Self::from_demonstration(self.skills[..self.demonstrated].to_vec())?;
        if demo.pose_dim != self.pose_dim {
            return Err(invalid("pose dimension does not match the skills".into()));
        }
        for (k, s) in self.skills.iter().enumerate().skip(self.demonstrated) {
            if s.id != SkillId(k as u32) {
                return Err(invalid(format!("skill {k} has id {}", s.id)));
            }
            if !matches!(s.origin, SkillOrigin::Recovery { .. }) {
                return Err(invalid(format!(
                    "skill {k} after the demonstration is not a recovery skill"
                )));
            }
            if s.goal.len() != self.pose_dim
                || s.goal.iter().chain(&s.gripper).any(|v| !v.is_finite())
            {
                return Err(invalid(format!("skill {k} has a malformed goal")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn demo() -> Vec<Skill> {
        (0..3)
            .map(|k| Skill {
                id: SkillId(k as u32),
                goal: vec![k as f64, 1.0],
                gripper: None,
                origin: SkillOrigin::Demonstration { index: k },
            })
            .collect()
    }

    #[test]
    fn ron_round_trip_keeps_provenance() {
        let mut lib = SkillLibrary::from_demonstration(demo()).unwrap();
        let id = lib.add_recovery(vec![0.5, 2.0], Some(1.0), 4, 2, RecoveryRule::Backtrack, 7);
        assert_eq!(id, SkillId(3));
        let text = lib.to_ron().unwrap();
        let back = SkillLibrary::from_ron(&text).unwrap();
        assert_eq!(back, lib);
        assert_eq!(back.recovery_between(4, 2), Some(SkillId(3)));
        assert_eq!(back.recovery_between(2, 4), None);
        assert_eq!(
            back.recoveries()[0].origin,
            SkillOrigin::Recovery {
                from_region: 4,
                to_region: 2,
                rule: RecoveryRule::Backtrack,
                episode: 7
            }
        );
    }

    #[test]
    fn demonstration_is_validated() {
        let mut d = demo();
        d[1].id = SkillId(5);
        assert!(matches!(
            SkillLibrary::from_demonstration(d),
            Err(RecoveryError::InvalidDemonstration { index: 1, .. })
        ));
        let mut d = demo();
        d[2].goal = vec![1.0];
        assert!(matches!(
            SkillLibrary::from_demonstration(d),
            Err(RecoveryError::InvalidDemonstration { index: 2, .. })
        ));
        assert!(matches!(
            SkillLibrary::from_demonstration(Vec::new()),
            Err(RecoveryError::InvalidDemonstration { index: 0, .. })
        ));
    }

    #[test]
    fn malformed_file_reports_its_position() {
        let err = SkillLibrary::from_ron("(format_version: 1, library: (").unwrap_err();
        assert!(matches!(
            err,
            RecoveryError::Parse {
                what: "skill library",
                line: 1,
                ..
            }
        ));
    }
}
