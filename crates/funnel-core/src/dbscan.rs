//! DBSCAN (Ester et al. 1996) over any pairwise distance, with an optional grid index.
//!
//! Neighbourhoods are strict, `D(x_i, x_j) < eps`, as in the paper, and include the point
//! itself; a point with at least `min_samples` neighbours is a core point. Clusters are
//! numbered in order of their first core point, neighbours are visited in ascending index
//! order, so the result depends only on the input order (and the core-point partition not
//! even on that). Noise points are reported as `None`.

use std::collections::HashMap;

/// Answers "which points lie within `eps` of point `i`".
pub trait Neighbours {
    /// Number of points.
    fn len(&self) -> usize;
    /// Whether there are no points.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Writes the indices `j` with `D(i, j) < eps` (including `i`) into `out`, ascending.
    /// `out` is cleared first.
    fn neighbours(&self, i: usize, out: &mut Vec<usize>);

    /// Like [`Neighbours::neighbours`], but only the `j` with `keep(j)`; `keep` is tested
    /// before the distance, so excluded points cost nothing.
    fn neighbours_where(&self, i: usize, keep: &dyn Fn(usize) -> bool, out: &mut Vec<usize>) {
        self.neighbours(i, out);
        out.retain(|&j| keep(j));
    }

    /// Whether point `i` has at least `k` neighbours (itself included); may stop counting at
    /// `k`.
    fn has_at_least(&self, i: usize, k: usize) -> bool {
        let mut out = Vec::new();
        self.neighbours(i, &mut out);
        out.len() >= k
    }
}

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
}

impl<F: Fn(usize, usize) -> f64> Neighbours for BruteForce<F> {
    fn len(&self) -> usize {
        self.n
    }
    fn neighbours(&self, i: usize, out: &mut Vec<usize>) {
        self.neighbours_where(i, &|_| true, out);
    }
    fn neighbours_where(&self, i: usize, keep: &dyn Fn(usize) -> bool, out: &mut Vec<usize>) {
        out.clear();
        out.extend((0..self.n).filter(|&j| keep(j) && (j == i || (self.dist)(i, j) < self.eps)));
    }
    fn has_at_least(&self, i: usize, k: usize) -> bool {
        let mut count = 0;
        for j in 0..self.n {
            if j == i || (self.dist)(i, j) < self.eps {
                count += 1;
                if count >= k {
                    return true;
                }
            }
        }
        false
    }
}

/// A uniform grid over up to three coordinates of each point, cell size `eps`, then an exact
/// check with the distance closure. Returns exactly the neighbours [`BruteForce`] returns,
/// provided `dist(i, j) >= |x_i[k] - x_j[k]|` for every indexed coordinate `k` (true for
/// `D_z`, since `||ds|| >= |ds_k|`).
pub struct GridIndex<F> {
    eps: f64,
    keys: Vec<[i64; 3]>,
    cells: HashMap<[i64; 3], Vec<usize>>,
    dims: usize,
    dist: F,
}

impl<F: Fn(usize, usize) -> f64> GridIndex<F> {
    /// Indexes `n` points by `coords(i)` (the first up-to-three entries are used).
    pub fn new<'a, C>(n: usize, eps: f64, coords: C, dist: F) -> Self
    where
        C: Fn(usize) -> &'a [f64],
    {
        let dims = (0..n).map(|i| coords(i).len()).min().unwrap_or(0).min(3);
        let mut keys = Vec::with_capacity(n);
        let mut cells: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
        for i in 0..n {
            let c = coords(i);
            let mut key = [0i64; 3];
            for (k, slot) in key.iter_mut().enumerate().take(dims) {
                *slot = (c[k] / eps).floor() as i64;
            }
            keys.push(key);
            cells.entry(key).or_default().push(i);
        }
        Self {
            eps,
            keys,
            cells,
            dims,
            dist,
        }
    }
}

impl<F: Fn(usize, usize) -> f64> GridIndex<F> {
    /// Calls `visit(j)` for every candidate in the cells around `i` until it returns false.
    fn scan(&self, i: usize, mut visit: impl FnMut(usize) -> bool) {
        let base = self.keys[i];
        let span = |k: usize| if k < self.dims { -1..=1 } else { 0..=0 };
        for dx in span(0) {
            for dy in span(1) {
                for dz in span(2) {
                    let key = [base[0] + dx, base[1] + dy, base[2] + dz];
                    if let Some(cell) = self.cells.get(&key) {
                        for &j in cell {
                            if !visit(j) {
                                return;
                            }
                        }
                    }
                }
            }
        }
    }
}

impl<F: Fn(usize, usize) -> f64> Neighbours for GridIndex<F> {
    fn len(&self) -> usize {
        self.keys.len()
    }
    fn neighbours(&self, i: usize, out: &mut Vec<usize>) {
        self.neighbours_where(i, &|_| true, out);
    }
    fn neighbours_where(&self, i: usize, keep: &dyn Fn(usize) -> bool, out: &mut Vec<usize>) {
        out.clear();
        self.scan(i, |j| {
            if keep(j) && (j == i || (self.dist)(i, j) < self.eps) {
                out.push(j);
            }
            true
        });
        out.sort_unstable();
    }
    fn has_at_least(&self, i: usize, k: usize) -> bool {
        let mut count = 0;
        self.scan(i, |j| {
            if j == i || (self.dist)(i, j) < self.eps {
                count += 1;
            }
            count < k
        });
        count >= k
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
pub fn dbscan<N: Neighbours>(points: &N, min_samples: usize) -> Clustering {
    assert!(min_samples >= 1, "dbscan: min_samples must be >= 1");
    let n = points.len();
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
        core[start] = true;
        labels[start] = Some(c);
        queue.clear();
        points.neighbours_where(start, &|k| labels[k].is_none(), &mut buf);
        for &k in &buf {
            labels[k] = Some(c);
            queue.push(k);
        }
        let mut head = 0;
        while head < queue.len() {
            let j = queue[head];
            head += 1;
            if visited[j] {
                continue;
            }
            visited[j] = true;
            if points.has_at_least(j, min_samples) {
                core[j] = true;
                points.neighbours_where(j, &|k| labels[k].is_none(), &mut buf);
                for &k in &buf {
                    labels[k] = Some(c);
                    queue.push(k);
                }
            }
        }
    }
    Clustering {
        labels,
        core,
        n_clusters,
    }
}
