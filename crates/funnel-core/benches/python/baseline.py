"""funnel-core's fit (Algorithm 1 and the value fit) in numpy / scipy / scikit-learn.

The baseline a user would write without funnel-core: the same model as `experiments fit`
with the paper's parameters (docs/MODEL.md), from the same experience log (the CSV format of
docs/YOUR_ROBOT.md). DBSCAN is scikit-learn's, over a sparse precomputed `D_z` matrix: a
kd-tree radius query under the Euclidean distance of `[s, w o_m]` (never larger than `D_z =
||ds|| + w ||do_m||`, so it finds every pair within `eps`), then the exact `D_z` of those
pairs. Gaussians, the Bhattacharyya merge (scikit-learn's DBSCAN with `min_samples = 1` over
the precomputed distances), novelty regions, the weights and the batch value iteration are
numpy and scipy.sparse.

    python baseline.py LOG.csv --out MODEL.json [--check RUST_MODEL.ron]

`--check` compares with the model `experiments fit` wrote for the same log: same regions
(adjusted Rand index 1.0 of the experiences' most likely regions, the same sample count
behind every clustered region, means and covariances close), the same funnels, and values
close. It exits with status 1 if they differ.
"""

import argparse
import json
import re
import sys

import numpy as np
import scipy.sparse as sp
from scipy.linalg import solve_triangular
from scipy.stats import chi2
from sklearn.cluster import DBSCAN
from sklearn.metrics import adjusted_rand_score
from sklearn.neighbors import NearestNeighbors

# The paper's parameters and funnel-core's defaults (crates/funnel-core/src/params.rs).
PARAMS = dict(
    eps_s=2.0,
    eps_phi=0.05,
    min_samples=3,
    mode_weight=1.0,
    cov_floor_pose=0.1,
    cov_floor_mode=0.01,
    gamma=0.95,
    alpha=0.5,
    tolerance=1e-6,
    max_sweeps=10_000,
    novelty_quantile=0.999,
    novelty_var_pose=1.0,
    novelty_var_mode=0.01,
    weight_floor=1e-9,
    greedy_prior_count=1.0,
)
LN_2PI = np.log(2.0 * np.pi)
PAIR_CHUNK = 2_000_000


def read_log(path):
    """The experience log as arrays: skill, reward, terminal code, z, z_next, s dimension."""
    with open(path) as f:
        header = f.readline().strip().lstrip("\ufeff").split(",")
    col = {name: k for k, name in enumerate(header)}
    codes = {"": 0.0, "goal": 1.0, "timeout": 2.0}
    data = np.loadtxt(
        path,
        delimiter=",",
        skiprows=1,
        ndmin=2,
        converters={col["terminal"]: lambda s: codes[s.strip()]},
    )

    def part(which, name):
        k = 0
        cols = []
        while f"{which}.{name}.{k}" in col:
            cols.append(col[f"{which}.{name}.{k}"])
            k += 1
        return cols

    dims = {name: len(part("z", name)) for name in ("pose", "object", "mode")}
    z_cols = part("z", "pose") + part("z", "object") + part("z", "mode")
    zn_cols = part("z_next", "pose") + part("z_next", "object") + part("z_next", "mode")
    return dict(
        skill=data[:, col["skill"]].astype(np.int64),
        reward=data[:, col["reward"]],
        terminal=data[:, col["terminal"]].astype(np.int64),
        z=np.ascontiguousarray(data[:, z_cols]),
        zn=np.ascontiguousarray(data[:, zn_cols]),
        s_dim=dims["pose"] + dims["object"],
    )


# --- DBSCAN over D_z -------------------------------------------------------------------


def d_z_graph(x, s_dim, eps, w):
    """Sparse matrix of D_z < eps (explicit entries, zeros included), from a kd-tree query."""
    scaled = np.hstack([x[:, :s_dim], w * x[:, s_dim:]])
    nn = NearestNeighbors(radius=eps, algorithm="kd_tree").fit(scaled)
    cand = nn.radius_neighbors_graph(scaled, mode="connectivity").tocoo()
    rows, cols = cand.row, cand.col
    keep_r, keep_c, keep_d = [], [], []
    for a in range(0, len(rows), PAIR_CHUNK):
        r, c = rows[a : a + PAIR_CHUNK], cols[a : a + PAIR_CHUNK]
        diff = x[r] - x[c]
        d = np.sqrt((diff[:, :s_dim] ** 2).sum(1)) + w * np.sqrt((diff[:, s_dim:] ** 2).sum(1))
        ok = d < eps
        keep_r.append(r[ok])
        keep_c.append(c[ok])
        keep_d.append(d[ok])
    n = len(x)
    return sp.csr_matrix(
        (np.concatenate(keep_d), (np.concatenate(keep_r), np.concatenate(keep_c))),
        shape=(n, n),
    )


def dbscan_labels(x, s_dim, p):
    """DBSCAN labels (-1 noise) under D_z < eps_s; strict, as funnel-core's."""
    if len(x) == 0:
        return np.zeros(0, dtype=np.int64)
    graph = d_z_graph(x, s_dim, p["eps_s"], p["mode_weight"])
    # scikit-learn's neighbourhoods are D <= eps; every stored distance is < eps_s already.
    db = DBSCAN(eps=p["eps_s"], min_samples=p["min_samples"], metric="precomputed")
    return db.fit(graph).labels_


def groups_of(labels):
    """Members (ascending) of each cluster, in label order."""
    return [np.flatnonzero(labels == k) for k in range(labels.max() + 1)] if len(labels) else []


# --- Gaussians ---------------------------------------------------------------------------


class Gauss:
    """N(mean, cov) with its Cholesky factor."""

    def __init__(self, mean, cov):
        self.mean, self.cov = mean, cov
        self.chol = np.linalg.cholesky(cov)
        self.log_det = 2.0 * np.log(np.diag(self.chol)).sum()

    @staticmethod
    def fit(x, reg):
        mean = x.mean(0)
        xc = x - mean
        return Gauss(mean, xc.T @ xc / len(x) + np.diag(reg))

    def maha(self, x):
        y = solve_triangular(self.chol, (x - self.mean).T, lower=True)
        return (y * y).sum(0)

    def log_pdf(self, x):
        return -0.5 * (len(self.mean) * LN_2PI + self.log_det + self.maha(x))


def bhattacharyya(a, b):
    avg = 0.5 * (a.cov + b.cov)
    chol = np.linalg.cholesky(avg)
    y = solve_triangular(chol, a.mean - b.mean, lower=True)
    log_det = 2.0 * np.log(np.diag(chol)).sum()
    return max(y @ y / 8.0 + 0.5 * (log_det - 0.5 * (a.log_det + b.log_det)), 0.0)


def merge_groups(gaussians, eps_phi):
    """Single-linkage groups under D_phi < eps_phi (DBSCAN, min_samples 1)."""
    k = len(gaussians)
    if k == 0:
        return []
    dist = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1, k):
            dist[i, j] = dist[j, i] = bhattacharyya(gaussians[i], gaussians[j])
    strict = np.nextafter(eps_phi, 0.0)
    labels = DBSCAN(eps=strict, min_samples=1, metric="precomputed").fit(dist).labels_
    return groups_of(labels)


def merged(members_of, gaussians, groups, z, reg):
    """Per group: the members' union (ascending) and its Gaussian (refitted if merged)."""
    out = []
    for g in groups:
        members = np.sort(np.concatenate([members_of[k] for k in g]))
        gauss = gaussians[g[0]] if len(g) == 1 else Gauss.fit(z[members], reg)
        out.append((members, gauss))
    return out


# --- Algorithm 1 -------------------------------------------------------------------------


def algorithm1(log, p, reg):
    """Regions (members, Gaussian) and funnels (region, skill) after the cross-skill merge."""
    z, zn, s_dim = log["z"], log["zn"], log["s_dim"]
    clusters = []  # (skill, members, Gaussian)
    for a in np.unique(log["skill"]):
        idx = np.flatnonzero(log["skill"] == a)
        skill_members = []
        for out in groups_of(dbscan_labels(zn[idx], s_dim, p)):
            psi = idx[out]
            for m in groups_of(dbscan_labels(z[psi], s_dim, p)):
                skill_members.append(psi[m])
        gaussians = [Gauss.fit(z[m], reg) for m in skill_members]
        groups = merge_groups(gaussians, p["eps_phi"])
        for members, gauss in merged(skill_members, gaussians, groups, z, reg):
            clusters.append((int(a), members, gauss))
    groups = merge_groups([c[2] for c in clusters], p["eps_phi"])
    regions = merged([c[1] for c in clusters], [c[2] for c in clusters], groups, z, reg)
    funnels = sorted({(r, clusters[k][0]) for r, g in enumerate(groups) for k in g})
    return regions, funnels


# --- The model update: novelty regions, funnels, weights, rewards, values ---------------


def log_densities(regions, x):
    return np.stack([g.log_pdf(x) for g in regions], axis=1)


def add_novelty_regions(regions, z, d, p, var):
    """A region N(z_t, diag(var)) for every input state that is an outlier of all regions."""
    threshold = chi2.ppf(p["novelty_quantile"], d)
    outlier = np.all(np.stack([g.maha(z) for g in regions], axis=1) > threshold, axis=1)
    novel = []
    for t in np.flatnonzero(outlier):
        if all(g.maha(z[t : t + 1])[0] > threshold for g in novel):
            novel.append(Gauss(z[t].copy(), np.diag(var)))
    return regions + novel, len(novel)


def softmax_rows(logits, floor):
    """Row-wise normalised exp (-inf entries get 0), weights below `floor` dropped."""
    m = logits.max(1, keepdims=True)
    m[~np.isfinite(m)] = 0.0
    w = np.exp(logits - m)
    w /= w.sum(1, keepdims=True)
    w[w < floor] = 0.0
    return w / w.sum(1, keepdims=True)


def weights(log, regions, funnels, p):
    """Input weights (n x F), next-state groups (sparse, one row per allowed skill and
    bootstrapped experience, with the experience of each row), funnel rewards."""
    z, zn, skill = log["z"], log["zn"], log["skill"]
    f_region = np.array([r for r, _ in funnels])
    f_skill = np.array([s for _, s in funnels])
    skills = np.unique(f_skill)
    lz = log_densities(regions, z)
    lz_f = lz[:, f_region]
    own = skill[:, None] == f_skill[None, :]
    w_in = softmax_rows(np.where(own, lz_f, -np.inf), p["weight_floor"])
    # Rewards: per funnel, the phi-weighted average over its skill's experiences.
    m = np.where(own, lz_f, -np.inf).max(0)
    phi = np.where(own, np.exp(lz_f - m), 0.0)
    reward = (phi * log["reward"][:, None]).sum(0) / phi.sum(0)
    # Next states: the skills with a funnel in the region of z' (all skills where none).
    lzn = log_densities(regions, zn)
    r_next = lzn.argmax(1)
    here = np.zeros((len(regions), len(skills)), dtype=bool)
    here[f_region, np.searchsorted(skills, f_skill)] = True
    allowed = here[r_next]
    allowed[~allowed.any(1)] = True
    bootstrap = log["terminal"] != 1
    rows, exp_of_row = [], []
    lzn_f = lzn[:, f_region]
    for k, s in enumerate(skills):
        sel = np.flatnonzero(bootstrap & allowed[:, k])
        logits = np.where(f_skill[None, :] == s, lzn_f[sel], -np.inf)
        rows.append(softmax_rows(logits, p["weight_floor"]))
        exp_of_row.append(sel)
    exp_of_row = np.concatenate(exp_of_row)
    order = np.argsort(exp_of_row, kind="stable")
    groups = sp.csr_matrix(np.vstack(rows)[order])
    return sp.csr_matrix(w_in), groups, exp_of_row[order], reward, bootstrap


def fit_values(w_in, groups, exp_of_row, rew, bootstrap, q, p, prior=(0.0, 0.0)):
    """Batch averaging of TD targets until the largest change is below the tolerance."""
    count, value = prior
    starts = np.flatnonzero(np.r_[True, exp_of_row[1:] != exp_of_row[:-1]])
    has_next = exp_of_row[starts]
    den = np.asarray(w_in.sum(0)).ravel() + count
    w_t = w_in.T.tocsr()
    for sweep in range(1, p["max_sweeps"] + 1):
        v_next = np.zeros(len(rew))
        v_next[has_next] = np.maximum.reduceat(groups @ q, starts)
        target = rew + p["gamma"] * np.where(bootstrap, v_next, 0.0)
        num = w_t @ target + count * value
        new = np.where(den > 0, q + p["alpha"] * (num / np.where(den > 0, den, 1) - q), q)
        change = np.abs(new - q).max()
        q = new
        if change < p["tolerance"]:
            break
    return q, sweep


def fit(log, p=PARAMS):
    d = log["z"].shape[1]
    s_dim = log["s_dim"]
    reg = np.r_[np.full(s_dim, p["cov_floor_pose"]), np.full(d - s_dim, p["cov_floor_mode"])]
    var = np.r_[np.full(s_dim, p["novelty_var_pose"]), np.full(d - s_dim, p["novelty_var_mode"])]
    regions, funnels = algorithm1(log, p, reg)
    samples = [len(m) for m, _ in regions]
    gaussians, n_novel = add_novelty_regions([g for _, g in regions], log["z"], d, p, var)
    # A funnel for every (region of z_t, skill) pair, in order of first appearance.
    r_of = log_densities(gaussians, log["z"]).argmax(1)
    known = set(funnels)
    for r, s in zip(r_of.tolist(), log["skill"].tolist()):
        if (r, s) not in known:
            known.add((r, s))
            funnels.append((r, s))
    w_in, groups, exp_of_row, reward, bootstrap = weights(log, gaussians, funnels, p)
    q, sweeps = fit_values(w_in, groups, exp_of_row, log["reward"], bootstrap, reward, p)
    r_min = min(0.0, log["reward"].min())
    prior = (p["greedy_prior_count"], r_min / (1.0 - p["gamma"]))
    q_greedy, _ = fit_values(w_in, groups, exp_of_row, log["reward"], bootstrap, q, p, prior)
    return dict(
        regions=[dict(mean=g.mean.tolist(), cov=g.cov.ravel().tolist()) for g in gaussians],
        samples=samples + [None] * n_novel,
        funnels=[
            dict(region=int(r), skill=int(s), reward=float(rw), q=float(v), q_greedy=float(vg))
            for (r, s), rw, v, vg in zip(funnels, reward, q, q_greedy)
        ],
        sweeps=sweeps,
    )


# --- Comparison with the Rust model ------------------------------------------------------


def read_rust_model(path):
    """Regions (mean, cov, samples or None) and funnels of a model file of funnel-core."""
    text = open(path).read()
    num = r"-?[0-9.]+(?:[eE][-+]?[0-9]+)?"

    def floats(s):
        return [float(v) for v in re.findall(num, s)]

    regions = []
    for m in re.finditer(
        r"gaussian:\s*(?:GaussianData)?\(\s*mean:\s*\[([^\]]*)\],\s*cov:\s*\[([^\]]*)\],?\s*\),\s*"
        r"origin:\s*(Clustered\(\s*samples:\s*(\d+)|Novel)",
        text,
    ):
        regions.append(
            dict(
                mean=floats(m.group(1)),
                cov=floats(m.group(2)),
                samples=int(m.group(4)) if m.group(4) else None,
            )
        )
    funnels = []
    for m in re.finditer(
        r"Funnel\(\s*region:\s*(\d+),\s*skill:\s*(?:SkillId)?\((\d+)\),\s*"
        r"reward:\s*(" + num + r"),\s*"
        r"q:\s*(" + num + r"),\s*(?:q_greedy:\s*Some\((" + num + r")\))?",
        text,
    ):
        funnels.append(
            dict(
                region=int(m.group(1)),
                skill=int(m.group(2)),
                reward=float(m.group(3)),
                q=float(m.group(4)),
                q_greedy=float(m.group(5)) if m.group(5) else None,
            )
        )
    return dict(regions=regions, funnels=funnels)


def most_likely_region(model, z):
    """Per input state, the index of its most likely region under `model`."""
    d = z.shape[1]
    regions = [
        Gauss(np.array(r["mean"]), np.array(r["cov"]).reshape(d, d)) for r in model["regions"]
    ]
    return log_densities(regions, z).argmax(1)


def largest_gap(pairs):
    """Largest |a - b| / (1 + |b|) over pairs of numbers or equal-length sequences."""
    gaps = (np.max(np.abs(np.subtract(a, b)) / (1.0 + np.abs(b))) for a, b in pairs)
    return max(gaps, default=0.0)


def check(ours, rust, z):
    """Prints the comparison; returns whether the models agree."""
    ari = adjusted_rand_score(most_likely_region(rust, z), most_likely_region(ours, z))
    regions = list(zip(ours["regions"], rust["regions"]))
    same_regions = len(ours["regions"]) == len(rust["regions"])
    same_samples = [r["samples"] for r in rust["regions"]] == ours["samples"]
    mean_gap = largest_gap((a["mean"], b["mean"]) for a, b in regions)
    cov_gap = largest_gap((a["cov"], b["cov"]) for a, b in regions)
    pairs = [(f["region"], f["skill"]) for f in ours["funnels"]]
    same_funnels = pairs == [(f["region"], f["skill"]) for f in rust["funnels"]]
    funnels = list(zip(ours["funnels"], rust["funnels"]))
    keys = ("reward", "q", "q_greedy")
    value_gap = largest_gap((a[k], b[k]) for a, b in funnels for k in keys if b[k] is not None)
    print(
        f"regions {len(ours['regions'])} (Rust {len(rust['regions'])}), adjusted Rand index "
        f"{ari:.6f}, samples per region equal: {same_samples}, largest relative difference "
        f"of a mean {mean_gap:.1e}, of a covariance {cov_gap:.1e}; funnels "
        f"{len(ours['funnels'])} (Rust {len(rust['funnels'])}), equal: {same_funnels}; "
        f"largest relative difference of a reward, q or q_greedy {value_gap:.1e}"
    )
    agree = ari == 1.0 and same_regions and same_samples and same_funnels
    return agree and max(mean_gap, cov_gap, value_gap) < 1e-9


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log", help="experience log (CSV)")
    ap.add_argument("--out", required=True, help="where to write the model (JSON)")
    ap.add_argument("--check", metavar="RUST_MODEL", help="model file of `experiments fit`")
    args = ap.parse_args()
    log = read_log(args.log)
    model = fit(log)
    with open(args.out, "w") as f:
        json.dump(model, f)
    print(
        f"{len(log['reward'])} experiences -> {len(model['regions'])} regions, "
        f"{len(model['funnels'])} funnels; Q after {model['sweeps']} sweeps; wrote {args.out}"
    )
    if args.check and not check(model, read_rust_model(args.check), log["z"]):
        sys.exit(1)


if __name__ == "__main__":
    main()
