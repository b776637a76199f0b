//! DBSCAN (Ester et al. 1996) over any pairwise distance ([`dbscan`], what Algorithm 1 uses
//! to merge Gaussians), and a faster grid DBSCAN over points stored as rows
//! ([`dbscan_points`], what Algorithm 1 uses to cluster experiences). Both give the same
//! result.
//!
//! Neighbourhoods are strict, `D(x_i, x_j) < eps`, as in the paper, and include the point
//! itself; a point with at least `min_samples` neighbours is a core point. Clusters are
//! numbered in order of their first core point; a border point (not core, within `eps` of a
//! core point) joins the lowest-numbered cluster with a core point within `eps`. The result
//! depends only on the input order (and the core-point partition not even on that). Noise
//! points are reported as `None`.

use crate::FunnelError;

/// All-pairs neighbour search over a distance closure: `O(n)` per query.
pub struct BruteForce<F> {
    n: usize,
    eps: f64,
    dist: F,
}

impl<F: Fn(usize, usize) -> f64> BruteForce<F> {
    /// Points `0..n` at pairwise distance `dist(i, j)`, neighbourhood radius `eps`.
    pub fn new(n: usize, eps: f64, dist: F) -> Self {
        Self { n, eps, dist }
    }

    /// Writes the `j` with `keep(j)` and `D(i, j) < eps` (including `i`) into `out`,
    /// ascending; `keep` is tested before the distance, so excluded points cost nothing.
    fn neighbours_where(&self, i: usize, keep: &dyn Fn(usize) -> bool, out: &mut Vec<usize>) {
        out.clear();
        out.extend((0..self.n).filter(|&j| keep(j) && (j == i || (self.dist)(i, j) < self.eps)));
    }

    /// Whether point `i` has at least `k` neighbours (itself included); stops counting at
    /// `k`.
    fn has_at_least(&self, i: usize, k: usize) -> bool {
        (0..self.n)
            .filter(|&j| j == i || (self.dist)(i, j) < self.eps)
            .nth(k - 1)
            .is_some()
    }
}

/// Result of a DBSCAN run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Clustering {
    /// Cluster of each point, `None` for noise.
    pub labels: Vec<Option<usize>>,
    /// Whether each point is a core point.
    pub core: Vec<bool>,
    /// Number of clusters.
    pub n_clusters: usize,
}

impl Clustering {
    /// Indices of the points of each cluster, ascending.
    pub fn members(&self) -> Vec<Vec<usize>> {
        let mut out = vec![Vec::new(); self.n_clusters];
        for (i, l) in self.labels.iter().enumerate() {
            if let Some(c) = l {
                out[*c].push(i);
            }
        }
        out
    }

    /// Indices of the noise points, ascending.
    pub fn noise(&self) -> Vec<usize> {
        (0..self.labels.len())
            .filter(|&i| self.labels[i].is_none())
            .collect()
    }
}

/// Runs DBSCAN with `min_samples` (>= 1; itself included) over `points`.
///
/// # Panics
/// If `min_samples` is 0 (a caller bug; [`crate::FunnelParams::check`] rejects it).
pub fn dbscan<F: Fn(usize, usize) -> f64>(
    points: &BruteForce<F>,
    min_samples: usize,
) -> Clustering {
    assert!(min_samples >= 1, "dbscan: min_samples must be >= 1");
    let n = points.n;
    let mut labels: Vec<Option<usize>> = vec![None; n];
    let mut core = vec![false; n];
    let mut visited = vec![false; n];
    let mut n_clusters = 0;
    let mut buf = Vec::new();
    let mut queue = Vec::new();
    // Points are labelled when they are queued. Only unlabelled points are looked up when a
    // core point expands, and core status stops counting at `min_samples`: the clusters are
    // those of the textbook algorithm (same expansion order, same border assignment), at a
    // fraction of the distance evaluations inside dense clusters.
    for start in 0..n {
        if visited[start] {
            continue;
        }
        visited[start] = true;
        if !points.has_at_least(start, min_samples) {
            continue;
        }
        let c = n_clusters;
        n_clusters += 1;
        labels[start] = Some(c);
        queue.clear();
        queue.push(start);
        let mut head = 0;
        while head < queue.len() {
            let j = queue[head];
            head += 1;
            if j != start {
                if visited[j] {
                    continue;
                }
                visited[j] = true;
                if !points.has_at_least(j, min_samples) {
                    continue;
                }
            }
            core[j] = true;
            points.neighbours_where(j, &|k| labels[k].is_none(), &mut buf);
            for &k in &buf {
                labels[k] = Some(c);
                queue.push(k);
            }
        }
    }
    Clustering {
        labels,
        core,
        n_clusters,
    }
}

/// One indexed axis of [`dbscan_points`]: coordinate `coord`, for which the distance obeys
/// `dist(a, b) >= factor * |a[coord] - b[coord]|` for all points (for `D_z`: factor 1 on
/// every coordinate of `s`, the mode weight `w` on every mode coordinate).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridAxis {
    /// Index of the coordinate within a point's row.
    pub coord: usize,
    /// Lower bound of the distance per unit of this coordinate, finite and `> 0`.
    pub factor: f64,
}

/// Relative widening of the grid cells beyond `eps / factor`: covers the rounding of the
/// cell keys, so that every pair whose computed distance is below `eps` lies in adjacent
/// cells.
const CELL_MARGIN: f64 = 1e-6;

/// An axis is indexed only while every key stays within this many cells of the origin (the
/// keys' rounding error stays far below [`CELL_MARGIN`]); beyond, it is left out, which
/// costs speed, never exactness.
const KEY_LIMIT: f64 = 1e8;

/// Points sorted by the cell of a uniform grid over up to three axes, and each cell's
/// neighbouring cells (itself first).
struct Grid {
    dim: usize,
    /// Rows in cell order; position `p` is input point `orig[p]`.
    pts: Vec<f64>,
    orig: Vec<usize>,
    cell_of: Vec<usize>,
    /// Positions of cell `c`: `cell_start[c]..cell_start[c + 1]`.
    cell_start: Vec<usize>,
    nbr_start: Vec<usize>,
    nbrs: Vec<usize>,
}

/// Per axis the key scale (`factor / cell side`), 0 for an axis left out.
fn key_scales(points: &[f64], dim: usize, axes: &[GridAxis], eps: f64) -> [(usize, f64); 3] {
    let mut scales = [(0, 0.0); 3];
    for (slot, a) in scales.iter_mut().zip(axes) {
        let scale = a.factor / (eps * (1.0 + CELL_MARGIN));
        let fits = points
            .chunks_exact(dim)
            .all(|x| (x[a.coord] * scale).abs() < KEY_LIMIT);
        *slot = (a.coord, if fits { scale } else { 0.0 });
    }
    scales
}

fn cell_key(x: &[f64], scales: &[(usize, f64); 3]) -> [i64; 3] {
    let mut key = [0; 3];
    for (k, &(coord, scale)) in key.iter_mut().zip(scales) {
        if scale > 0.0 {
            *k = (x[coord] * scale).floor() as i64;
        }
    }
    key
}

impl Grid {
    fn new(points: &[f64], dim: usize, axes: &[GridAxis], eps: f64) -> Self {
        let scales = key_scales(points, dim, axes, eps);
        let mut keyed: Vec<([i64; 3], usize)> = points
            .chunks_exact(dim)
            .enumerate()
            .map(|(i, x)| (cell_key(x, &scales), i))
            .collect();
        keyed.sort_unstable();
        let n = keyed.len();
        let mut grid = Grid {
            dim,
            pts: Vec::with_capacity(points.len()),
            orig: Vec::with_capacity(n),
            cell_of: Vec::with_capacity(n),
            cell_start: Vec::new(),
            nbr_start: vec![0],
            nbrs: Vec::new(),
        };
        let mut keys: Vec<[i64; 3]> = Vec::new();
        for (p, &(key, i)) in keyed.iter().enumerate() {
            if keys.last() != Some(&key) {
                keys.push(key);
                grid.cell_start.push(p);
            }
            grid.cell_of.push(keys.len() - 1);
            grid.orig.push(i);
            grid.pts.extend_from_slice(&points[i * dim..(i + 1) * dim]);
        }
        grid.cell_start.push(n);
        grid.link_cells(&keys, &scales);
        grid
    }

    /// Fills the neighbour lists: the cells whose keys differ by at most 1 on every indexed
    /// axis, the cell itself first.
    fn link_cells(&mut self, keys: &[[i64; 3]], scales: &[(usize, f64); 3]) {
        let span = |k: usize| if scales[k].1 > 0.0 { -1..=1 } else { 0..=0 };
        let mut offsets = vec![[0i64; 3]];
        for dx in span(0) {
            for dy in span(1) {
                for dz in span(2) {
                    if [dx, dy, dz] != [0, 0, 0] {
                        offsets.push([dx, dy, dz]);
                    }
                }
            }
        }
        for key in keys {
            for o in &offsets {
                let k = [key[0] + o[0], key[1] + o[1], key[2] + o[2]];
                if let Ok(c) = keys.binary_search(&k) {
                    self.nbrs.push(c);
                }
            }
            self.nbr_start.push(self.nbrs.len());
        }
    }

    fn len(&self) -> usize {
        self.orig.len()
    }

    #[inline]
    fn row(&self, p: usize) -> &[f64] {
        &self.pts[p * self.dim..(p + 1) * self.dim]
    }

    #[inline]
    fn neighbour_cells(&self, p: usize) -> &[usize] {
        let c = self.cell_of[p];
        &self.nbrs[self.nbr_start[c]..self.nbr_start[c + 1]]
    }

    /// Whether position `p` has at least `k` neighbours (itself included), counting up to `k`.
    fn has_at_least(
        &self,
        p: usize,
        k: usize,
        eps: f64,
        dist: &impl Fn(&[f64], &[f64]) -> f64,
    ) -> bool {
        let x = self.row(p);
        self.neighbour_cells(p)
            .iter()
            .flat_map(|&c| self.cell_start[c]..self.cell_start[c + 1])
            .filter(|&q| q == p || dist(x, self.row(q)) < eps)
            .nth(k - 1)
            .is_some()
    }
}

/// Disjoint sets over positions (union by size, path halving).
struct UnionFind {
    parent: Vec<usize>,
    size: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n).collect(),
            size: vec![1; n],
        }
    }

    #[inline]
    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }

    /// Joins the sets of the roots `a` and `b`; returns the new root.
    fn union_roots(&mut self, a: usize, b: usize) -> usize {
        let (big, small) = if self.size[a] >= self.size[b] {
            (a, b)
        } else {
            (b, a)
        };
        self.parent[small] = big;
        self.size[big] += self.size[small];
        big
    }
}

/// The connected components of the core points (an edge wherever `D < eps`), found with
/// union-find. Per cell, the core points are kept so that a leading run of them is known to
/// be in one component: a core point whose component holds that run skips it without a
/// single distance, so once a dense region is connected, each core point costs one check per
/// neighbouring cell.
struct CoreComponents {
    /// Core positions grouped by cell: cell `c`'s are `members[start[c]..start[c + 1]]`.
    members: Vec<usize>,
    start: Vec<usize>,
    /// `members[start[c]..start[c] + known[c]]` share the component of `members[start[c]]`.
    known: Vec<usize>,
    sets: UnionFind,
}

impl CoreComponents {
    fn new(grid: &Grid, core: &[bool]) -> Self {
        let mut members = Vec::new();
        let mut start = vec![0];
        for c in 0..grid.cell_start.len() - 1 {
            members.extend((grid.cell_start[c]..grid.cell_start[c + 1]).filter(|&p| core[p]));
            start.push(members.len());
        }
        Self {
            known: vec![0; start.len() - 1],
            members,
            start,
            sets: UnionFind::new(grid.len()),
        }
    }

    /// Joins core point `p` with every core point within `eps` in its neighbouring cells.
    fn link<F: Fn(&[f64], &[f64]) -> f64>(&mut self, grid: &Grid, p: usize, eps: f64, dist: &F) {
        let x = grid.row(p);
        let mut root = self.sets.find(p);
        for &c in grid.neighbour_cells(p) {
            root = self.link_cell(grid, x, root, c, eps, dist);
        }
    }

    /// [`CoreComponents::link`] for one cell `c`; `root` is the root of `p` (at `x`), and the
    /// root after the joins is returned.
    fn link_cell<F: Fn(&[f64], &[f64]) -> f64>(
        &mut self,
        grid: &Grid,
        x: &[f64],
        mut root: usize,
        c: usize,
        eps: f64,
        dist: &F,
    ) -> usize {
        let (from, to) = (self.start[c], self.start[c + 1]);
        if from == to {
            return root;
        }
        let mut joined = self.sets.find(self.members[from]) == root;
        let mut k = if joined { from + self.known[c] } else { from };
        while k < to {
            let q = self.members[k];
            let rq = self.sets.find(q);
            if rq != root {
                let near = dist(x, grid.row(q)) < eps;
                if !near {
                    k += 1;
                    continue;
                }
                root = self.sets.union_roots(root, rq);
            }
            // q is in p's component now.
            if k < from + self.known[c] {
                // ... and with it the whole leading run.
                joined = true;
                k = from + self.known[c];
                continue;
            }
            if joined {
                self.members.swap(k, from + self.known[c]);
                self.known[c] += 1;
            }
            k += 1;
        }
        root
    }
}

/// The lowest cluster with a core point within `eps` of the non-core position `p`.
fn border_label<F: Fn(&[f64], &[f64]) -> f64>(
    grid: &Grid,
    comps: &CoreComponents,
    labels: &[Option<usize>],
    p: usize,
    eps: f64,
    dist: &F,
) -> Option<usize> {
    let x = grid.row(p);
    let mut best: Option<usize> = None;
    for &c in grid.neighbour_cells(p) {
        for &q in &comps.members[comps.start[c]..comps.start[c + 1]] {
            // Core points all have a label.
            let Some(l) = labels[q] else { continue };
            if best.is_none_or(|b| l < b) && dist(x, grid.row(q)) < eps {
                best = Some(l);
            }
        }
    }
    best
}

fn check_points_args(
    points: &[f64],
    dim: usize,
    axes: &[GridAxis],
    eps: f64,
    min_samples: usize,
) -> Result<(), FunnelError> {
    let invalid = |field, value: String, reason| FunnelError::InvalidParam {
        field,
        value,
        reason,
    };
    if dim == 0 || !points.len().is_multiple_of(dim) {
        return Err(invalid(
            "dim",
            dim.to_string(),
            "must be >= 1 and divide the number of values",
        ));
    }
    if !(eps.is_finite() && eps > 0.0) {
        return Err(invalid("eps", eps.to_string(), "must be finite and > 0"));
    }
    if min_samples == 0 {
        return Err(invalid("min_samples", "0".into(), "must be >= 1"));
    }
    let bad_axis = |a: &GridAxis| a.coord >= dim || !(a.factor.is_finite() && a.factor > 0.0);
    if axes.len() > 3 || axes.iter().any(bad_axis) {
        return Err(invalid(
            "axes",
            format!("{axes:?}"),
            "at most 3, each with coord < dim and a finite factor > 0",
        ));
    }
    Ok(())
}

/// DBSCAN over the rows of `points` (row-major, `dim` values a point) under `dist`, with a
/// uniform grid over `axes` (at most three; none is brute force). Returns exactly what
/// [`dbscan`] returns over [`BruteForce`] with the same distance, provided `dist` is
/// symmetric and every axis obeys its bound (see [`GridAxis`]).
///
/// The result is computed from its definition rather than by expanding clusters point by
/// point: core points first (each counts its neighbours only up to `min_samples`), then the
/// connected components of the core points (union-find; per cell, a leading run of core
/// points known to be in one component, which a core point of that component skips without
/// a distance), numbered in order of their first core point, then each border point joins
/// the lowest-numbered component with a core point within `eps`. Inside a dense cluster this
/// costs a few distances per point instead of one per pair of neighbours; points of
/// different clusters that share grid cells still cost a distance per pair.
///
/// # Errors
/// [`FunnelError::InvalidParam`] if `dim` is 0 or does not divide `points.len()`, `eps` is
/// not finite and positive, `min_samples` is 0, or an axis is invalid.
pub fn dbscan_points<F>(
    points: &[f64],
    dim: usize,
    axes: &[GridAxis],
    eps: f64,
    min_samples: usize,
    dist: F,
) -> Result<Clustering, FunnelError>
where
    F: Fn(&[f64], &[f64]) -> f64,
{
    check_points_args(points, dim, axes, eps, min_samples)?;
    let grid = Grid::new(points, dim, axes, eps);
    let n = grid.len();
    let core: Vec<bool> = (0..n)
        .map(|p| grid.has_at_least(p, min_samples, eps, &dist))
        .collect();
    let mut pos_of = vec![0; n];
    for (p, &i) in grid.orig.iter().enumerate() {
        pos_of[i] = p;
    }
    let mut comps = CoreComponents::new(&grid, &core);
    for &p in pos_of.iter().filter(|&&p| core[p]) {
        comps.link(&grid, p, eps, &dist);
    }
    // Components numbered in order of their first core point (input order).
    let mut number = vec![usize::MAX; n];
    let mut labels = vec![None; n];
    let mut n_clusters = 0;
    for &p in pos_of.iter().filter(|&&p| core[p]) {
        let r = comps.sets.find(p);
        if number[r] == usize::MAX {
            number[r] = n_clusters;
            n_clusters += 1;
        }
        labels[p] = Some(number[r]);
    }
    for p in (0..n).filter(|&p| !core[p]) {
        labels[p] = border_label(&grid, &comps, &labels, p, eps, &dist);
    }
    Ok(Clustering {
        labels: pos_of.iter().map(|&p| labels[p]).collect(),
        core: pos_of.iter().map(|&p| core[p]).collect(),
        n_clusters,
    })
}
