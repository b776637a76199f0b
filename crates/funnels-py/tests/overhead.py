"""The Python bindings' overhead: `FunnelModel.fit` and a greedy query from Python against
the same Rust calls on the same data (the reference example), written to
docs/PERFORMANCE.md.

    CARGO_TARGET_DIR=target/py cargo build --release -p funnels-py --example reference
    FUNNELS_REFERENCE=target/py/release/examples/reference \
        crates/funnels-py/.venv/bin/python crates/funnels-py/tests/overhead.py
"""

import os
import pathlib
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).parent))

import funnels  # noqa: E402
from conftest import LAYOUT, ROOT, chain_data, run_reference, write_ron_log  # noqa: E402

REPEAT = 7


def best(f, repeat=REPEAT):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def measure(episodes: int, binary: pathlib.Path, tmp: pathlib.Path) -> tuple:
    data = chain_data(episodes)
    params = funnels.FunnelParams()
    log, ron_params, qfile = tmp / "log.ron", tmp / "params.ron", tmp / "q.csv"
    write_ron_log(log, data)
    ron_params.write_text(params.to_ron())
    zs = data["z"][:: max(1, len(data["z"]) // 200)]
    qfile.write_text("\n".join(",".join(repr(float(v)) for v in z) for z in zs) + "\n")
    rust = run_reference(binary, log, ron_params, qfile, repeat=REPEAT)

    def fit():
        return funnels.FunnelModel.fit(data["z"], data["a"], data["r"], data["z_next"],
                                       data["done"], LAYOUT, params, duration=data["duration"])

    model = fit()
    assert model.to_ron() == rust["model_ron"]
    fit_s = best(fit)
    rows = list(zs)
    greedy_s = best(lambda: [model.greedy(z) for z in rows]) / len(rows)
    states = [funnels.AugmentedState(z[:2], None, z[2:]) for z in rows]
    state_s = best(lambda: [model.greedy(z) for z in states]) / len(rows)
    rust_q = rust["greedy_seconds_per_query"]
    return len(data["a"]), fit_s, rust["fit_seconds"], greedy_s, state_s, rust_q


def main() -> None:
    binary = pathlib.Path(os.environ.get("FUNNELS_REFERENCE", ROOT / "target/py/release/examples/reference"))
    print(f"numpy {np.__version__}, best of {REPEAT}")
    print("| experiences | fit, Python | fit, Rust | ratio | greedy, Python (numpy row) "
          "| greedy, Python (AugmentedState) | greedy, Rust | ratios |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        for episodes in (50, 250, 1000):
            n, fp, fr, gp, gs, gr = measure(episodes, binary, pathlib.Path(tmp))
            print(f"| {n} | {fp * 1e3:.2f} ms | {fr * 1e3:.2f} ms | {fp / fr:.2f} | "
                  f"{gp * 1e6:.2f} µs | {gs * 1e6:.2f} µs | {gr * 1e6:.3f} µs | "
                  f"{gp / gr:.1f} / {gs / gr:.1f} |")


if __name__ == "__main__":
    main()
