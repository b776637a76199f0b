//! Dense feature rows of experiences and the state distance `D_z`.

use crate::dbscan::GridAxis;
use crate::{Experience, StateLayout};

/// Feature rows `[s, o_m]` (or `[s]` without modes), stored contiguously.
#[derive(Clone, Debug, Default)]
pub struct FeatureRows {
    dim: usize,
    data: Vec<f64>,
}

impl FeatureRows {
    /// Rows of the input states (`next == false`) or next states (`next == true`).
    pub fn of_experiences(experiences: &[Experience], next: bool, with_mode: bool) -> Self {
        let mut rows = Self::default();
        let mut buf = Vec::new();
        for e in experiences {
            let z = if next { &e.z_next } else { &e.z };
            z.features_into(with_mode, &mut buf);
            rows.dim = buf.len();
            rows.data.extend_from_slice(&buf);
        }
        rows
    }

    /// Dimension of each row.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.dim).unwrap_or(0)
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row `i`.
    #[inline]
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }
}

/// The paper's state distance `D_z = ||s_i - s_j|| + w ||o_i - o_j||` over feature rows whose
/// first `s_dim` entries are `s` and the rest `o_m`.
#[derive(Clone, Copy, Debug)]
pub struct StateDistance {
    s_dim: usize,
    mode_weight: f64,
}

impl StateDistance {
    /// `D_z` for a layout, with or without the mode part.
    pub fn new(layout: StateLayout, mode_weight: f64) -> Self {
        Self {
            s_dim: layout.s_dim(),
            mode_weight,
        }
    }

    /// Up to three coordinates of rows of dimension `dim` along which `D_z` is bounded below
    /// by the coordinate's difference, for a grid index: those of `s` with factor 1
    /// (`||ds|| >= |ds_k|`), then those of `o_m` with factor `w` (`w ||dm|| >= w |dm_k|`;
    /// none if `w = 0`).
    pub fn grid_axes(&self, dim: usize) -> Vec<GridAxis> {
        (0..dim)
            .map(|coord| GridAxis {
                coord,
                factor: if coord < self.s_dim {
                    1.0
                } else {
                    self.mode_weight
                },
            })
            .filter(|a| a.factor > 0.0)
            .take(3)
            .collect()
    }

    /// `D_z(a, b)`. Rows without a mode part reduce to `||s_a - s_b||`.
    #[inline]
    pub fn eval(&self, a: &[f64], b: &[f64]) -> f64 {
        let (sa, oa) = a.split_at(self.s_dim.min(a.len()));
        let (sb, ob) = b.split_at(self.s_dim.min(b.len()));
        let ds: f64 = sa.iter().zip(sb).map(|(x, y)| (x - y) * (x - y)).sum();
        let dm: f64 = oa.iter().zip(ob).map(|(x, y)| (x - y) * (x - y)).sum();
        ds.sqrt() + self.mode_weight * dm.sqrt()
    }
}

/// Diagonal regulariser for feature rows: `cov_floor_pose` on `s`, `cov_floor_mode` on `o_m`.
pub fn regulariser(layout: StateLayout, with_mode: bool, pose: f64, mode: f64) -> Vec<f64> {
    let mut r = vec![pose; layout.s_dim()];
    if with_mode {
        r.extend(std::iter::repeat_n(mode, layout.mode));
    }
    r
}
