//! Algorithm 1 of the paper (learning funnels in state space) and the cross-skill merge of
//! input distributions (Sec. III-B, last paragraph).

use serde::{Deserialize, Serialize};

use crate::dbscan::{BruteForce, Clustering, dbscan, dbscan_points};
use crate::features::{FeatureRows, StateDistance, regulariser};
use crate::{Experience, FunnelConfig, FunnelError, Gaussian, SkillId, StateLayout};

/// One input cluster of one skill, before the cross-skill merge.
#[derive(Clone, Debug)]
pub struct SkillCluster {
    /// The skill.
    pub skill: SkillId,
    /// Indices of the experiences whose input states form the cluster.
    pub members: Vec<usize>,
    /// Maximum-likelihood Gaussian of the members' input states.
    pub gaussian: Gaussian,
}

/// What Algorithm 1 did, for inspection.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ClusterReport {
    /// Per skill: (skill, output clusters, input clusters before merge, after merge).
    pub per_skill: Vec<(SkillId, usize, usize, usize)>,
    /// Experiences whose next state was DBSCAN noise (line 5).
    pub noise_next: usize,
    /// Experiences whose input state was DBSCAN noise within its output cluster (line 8).
    pub noise_input: usize,
    /// Regions after the cross-skill merge.
    pub regions: usize,
}

/// Result of Algorithm 1 plus the cross-skill merge.
#[derive(Clone, Debug)]
pub struct Algorithm1 {
    /// Input Gaussians `phi` shared across skills, with the experiences behind each.
    pub regions: Vec<(Gaussian, Vec<usize>)>,
    /// Funnels as (region index, skill) pairs, sorted, without duplicates.
    pub funnels: Vec<(usize, SkillId)>,
    /// Counts for inspection.
    pub report: ClusterReport,
}

/// DBSCAN over `D_z` of the rows `idx` (line 5 or line 8), on a grid over the axes where
/// `D_z` bounds a coordinate's difference.
fn cluster_rows(
    rows: &FeatureRows,
    idx: &[usize],
    dist: StateDistance,
    eps: f64,
    min_samples: usize,
) -> Result<Clustering, FunnelError> {
    let points: Vec<f64> = idx.iter().flat_map(|&t| rows.row(t)).copied().collect();
    let axes = dist.grid_axes(rows.dim());
    dbscan_points(&points, rows.dim(), &axes, eps, min_samples, |a, b| {
        dist.eval(a, b)
    })
}

/// Single-linkage groups of Gaussians under `D_phi < eps_phi` (DBSCAN with
/// `min_samples = 1` over the Bhattacharyya distance).
fn merge_groups(gaussians: &[&Gaussian], eps_phi: f64) -> Vec<Vec<usize>> {
    let dist = |i: usize, j: usize| gaussians[i].bhattacharyya(gaussians[j]);
    dbscan(&BruteForce::new(gaussians.len(), eps_phi, dist), 1).members()
}

fn fit_members(
    rows: &FeatureRows,
    members: &[usize],
    reg: &[f64],
) -> Result<Gaussian, FunnelError> {
    Gaussian::fit(members.iter().map(|&t| rows.row(t)), reg)
}

/// Runs Algorithm 1 on validated experiences with the given layout.
///
/// Per skill `a` (ascending id): cluster the next states `z'` of its experiences with DBSCAN
/// over `D_z` (line 5); within each output cluster, cluster the input states `z` (line 8);
/// merge the skill's input clusters whose Gaussians are within `eps_phi` (line 11). Then merge
/// input Gaussians across all skills under the same condition and refit each merged group
/// from its combined samples (Sec. III-B). Without contact modes (`use_contact_modes =
/// false`) the mode part is dropped from the distance and from the Gaussians.
pub fn algorithm1(
    experiences: &[Experience],
    layout: StateLayout,
    config: &FunnelConfig,
) -> Result<Algorithm1, FunnelError> {
    let with_mode = config.use_contact_modes;
    let setup = Setup {
        z: FeatureRows::of_experiences(experiences, false, with_mode),
        zn: FeatureRows::of_experiences(experiences, true, with_mode),
        dist: StateDistance::new(layout, config.mode_distance_weight),
        reg: regulariser(
            layout,
            with_mode,
            config.cov_floor_pose,
            config.cov_floor_mode,
        ),
        config,
    };
    let mut skills: Vec<SkillId> = experiences.iter().map(|e| e.skill).collect();
    skills.sort_unstable();
    skills.dedup();

    let mut report = ClusterReport::default();
    let mut clusters: Vec<SkillCluster> = Vec::new();
    for &a in &skills {
        let idx: Vec<usize> = (0..experiences.len())
            .filter(|&t| experiences[t].skill == a)
            .collect();
        cluster_skill(&setup, a, &idx, &mut clusters, &mut report)?;
    }
    let (regions, funnels) = cross_skill_merge(&setup, &clusters)?;
    report.regions = regions.len();
    Ok(Algorithm1 {
        regions,
        funnels,
        report,
    })
}

/// What every step of Algorithm 1 reads.
struct Setup<'a> {
    /// Feature rows of the input states `z`.
    z: FeatureRows,
    /// Feature rows of the next states `z'`.
    zn: FeatureRows,
    /// `D_z`.
    dist: StateDistance,
    /// The covariance floor of every fitted Gaussian.
    reg: Vec<f64>,
    /// The model's configuration.
    config: &'a FunnelConfig,
}

/// Lines 5-12 for skill `a`, whose experiences are `idx`: its output clusters (line 5), the
/// input clusters within each (lines 6-9), merged (line 11) and pushed onto `clusters`
/// (line 12).
fn cluster_skill(
    s: &Setup<'_>,
    a: SkillId,
    idx: &[usize],
    clusters: &mut Vec<SkillCluster>,
    report: &mut ClusterReport,
) -> Result<(), FunnelError> {
    let (eps, min_samples) = (s.config.eps_s, s.config.min_samples);
    let out = cluster_rows(&s.zn, idx, s.dist, eps, min_samples)?;
    report.noise_next += out.noise().len();
    let mut skill_clusters: Vec<Vec<usize>> = Vec::new();
    for members in out.members() {
        let psi: Vec<usize> = members.iter().map(|&i| idx[i]).collect();
        let inp = cluster_rows(&s.z, &psi, s.dist, eps, min_samples)?;
        report.noise_input += inp.noise().len();
        for m in inp.members() {
            skill_clusters.push(m.iter().map(|&i| psi[i]).collect());
        }
    }
    let before = skill_clusters.len();
    let after = merge_skill_clusters(s, a, &skill_clusters, clusters)?;
    report.per_skill.push((a, out.n_clusters, before, after));
    Ok(())
}

/// Line 11: merges the input clusters `skill_clusters` of skill `a` whose Gaussians are
/// within `eps_phi`, refitting a merged group from its combined members, and pushes them
/// onto `clusters`. Returns how many there are after the merge.
fn merge_skill_clusters(
    s: &Setup<'_>,
    a: SkillId,
    skill_clusters: &[Vec<usize>],
    clusters: &mut Vec<SkillCluster>,
) -> Result<usize, FunnelError> {
    let gaussians = skill_clusters
        .iter()
        .map(|m| fit_members(&s.z, m, &s.reg))
        .collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&Gaussian> = gaussians.iter().collect();
    let groups = merge_groups(&refs, s.config.eps_phi);
    let after = groups.len();
    for g in groups {
        let mut members: Vec<usize> = g
            .iter()
            .flat_map(|&k| skill_clusters[k].iter().copied())
            .collect();
        members.sort_unstable();
        let gaussian = if g.len() == 1 {
            gaussians[g[0]].clone()
        } else {
            fit_members(&s.z, &members, &s.reg)?
        };
        clusters.push(SkillCluster {
            skill: a,
            members,
            gaussian,
        });
    }
    Ok(after)
}

/// Regions and funnels as (region, skill) pairs, sorted, without repeats.
type Merged = (Vec<(Gaussian, Vec<usize>)>, Vec<(usize, SkillId)>);

/// The cross-skill merge: the input clusters of all skills whose Gaussians are within
/// `eps_phi` become one region, refitted from the combined samples; each skill of a merged
/// cluster gets a funnel from that region.
fn cross_skill_merge(s: &Setup<'_>, clusters: &[SkillCluster]) -> Result<Merged, FunnelError> {
    let refs: Vec<&Gaussian> = clusters.iter().map(|c| &c.gaussian).collect();
    let groups = merge_groups(&refs, s.config.eps_phi);
    let mut regions = Vec::with_capacity(groups.len());
    let mut funnels = Vec::new();
    for (r, g) in groups.iter().enumerate() {
        let mut members: Vec<usize> = g
            .iter()
            .flat_map(|&k| clusters[k].members.iter().copied())
            .collect();
        members.sort_unstable();
        let gaussian = if g.len() == 1 {
            clusters[g[0]].gaussian.clone()
        } else {
            fit_members(&s.z, &members, &s.reg)?
        };
        for &k in g {
            funnels.push((r, clusters[k].skill));
        }
        regions.push((gaussian, members));
    }
    funnels.sort_unstable();
    funnels.dedup();
    Ok((regions, funnels))
}
