"""Times `experiments fit` against baseline.py on the same experience logs.

For every size: writes the synthetic chain (the bench's data, `chain_log` example) as a CSV
log, fits it once with each and checks that both found the same model (baseline.py
--check), then times each whole command `--runs` times, alternating, and keeps the fastest
run (wall clock: process start, reading the log, the fit, writing the model). Both run on one
core (the BLAS and OpenMP pools of numpy and scikit-learn are limited to one thread). Prints
a Markdown table.

    scripts/python-baseline-env
    crates/funnel-core/benches/python/.venv/bin/python \\
        crates/funnel-core/benches/python/compare.py [--sizes 1000,10000] [--runs 3]
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[3]
ONE_THREAD = {
    k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
}


def run(cmd, env=None):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)


def timed(cmd, env=None):
    start = time.perf_counter()
    run(cmd, env)
    return time.perf_counter() - start


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="1000,3000,10000,30000,100000")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--dir", default=str(ROOT / "target" / "baseline"), help="logs and models")
    ap.add_argument("--no-build", action="store_true", help="use the binaries as they are")
    args = ap.parse_args()
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release"
    if not args.no_build:
        cargo = ["cargo", "build", "--release", "--manifest-path", str(ROOT / "Cargo.toml")]
        run(cargo + ["-p", "experiments"])
        run(cargo + ["-p", "funnel-core", "--example", "chain_log"])
    out = Path(args.dir)
    out.mkdir(parents=True, exist_ok=True)
    py_env = {**os.environ, **ONE_THREAD}
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        log = out / f"chain_{n}.csv"
        if not log.exists():
            run([str(target / "examples" / "chain_log"), str(n), str(log)])
        rust = [str(target / "experiments"), "fit", "--experiences", str(log)]
        rust += ["--out", str(out / f"rust_{n}.ron")]
        py = [sys.executable, str(HERE / "baseline.py"), str(log)]
        py += ["--out", str(out / f"baseline_{n}.json")]
        run(rust)
        print(f"{n} experiences: ", end="", flush=True)
        subprocess.run(py + ["--check", str(out / f"rust_{n}.ron")], check=True, env=py_env)
        t_rust, t_py = [], []
        for _ in range(args.runs):
            t_rust.append(timed(rust))
            t_py.append(timed(py, py_env))
        rows.append((n, min(t_rust), min(t_py)))
        print(f"  experiments fit {min(t_rust):.3f} s, baseline.py {min(t_py):.2f} s", flush=True)
    print("\n| experiences | `experiments fit` | `baseline.py` | ratio |")
    print("|---:|---:|---:|---:|")
    for n, r, p in rows:
        print(f"| {n:,} | {r:.3f} s | {p:.2f} s | {p / r:.0f} |".replace(",", " "))


if __name__ == "__main__":
    main()
