"""Measures, per Meta-World task, the demonstration cut from the task's scripted expert
(`funnels.gym.metaworld_demonstration`) run open loop through the adapter over seeded
episodes, and the adapter's own overhead per skill as a fraction of the time in
Meta-World's `env.step` (docs/GYM.md, "Measured"). Not a test (pytest does not collect it).

    python crates/funnels-py/tests/metaworld_gym/measure.py --tasks drawer-open-v3 \\
        --object-noise 0.5 --episodes 200
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np

import funnels.bench as fb
import funnels.gym as fg


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", nargs="+", default=["drawer-open-v3", "peg-insert-side-v3"])
    ap.add_argument("--object-noise", type=float, nargs="+", default=[0.5],
                    help="fractions of Meta-World's object-position range (one, or one per task)")
    ap.add_argument("--goal-noise-cm", type=float, default=1.0)
    ap.add_argument("--tolerance-cm", type=float, default=2.0, help="Douglas-Peucker tolerance")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--expert", action="store_true",
                    help="also the scripted expert closed loop on the same scenes (no goal noise)")
    ap.add_argument("--expert-only", action="store_true", help="only the expert, not the demonstration")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")  # the experts' "Constant(s) may be too high"
    noises = args.object_noise * (len(args.tasks) if len(args.object_noise) == 1 else 1)
    if len(noises) != len(args.tasks):
        ap.error("--object-noise: one value, or one per task")
    print("| task | object noise | goal noise (cm) | skills | demo success | s.e. | wall s/episode "
          "| sim s/episode | adapter overhead per skill |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, noise in zip(args.tasks, noises):
        params = fg.SkillParams(goal_noise_cm=args.goal_noise_cm)
        adapter, task = fg.metaworld_adapter(name, noise, params)
        skills = fg.metaworld_demonstration(adapter, task, args.tolerance_cm, report=None).skills
        for k, s in enumerate(skills):
            print(f"  skill {k}: goal {np.round(s.goal, 1)} cm, gripper {s.gripper}", file=sys.stderr)
        sim = []
        t0 = time.perf_counter()
        wins = []
        for e in range(0 if args.expert_only else args.episodes):
            rate, w = fg.evaluate_demonstration(adapter, skills, 1, args.first_seed + e)
            wins += w
            sim.append(adapter.elapsed_s)
        if args.expert or args.expert_only:
            # The benchmark's expert baseline (funnels.bench.expert_episode): the same scenes
            # as the adapter's episodes of these seeds, the same time limit.
            expert = fg.metaworld_expert(name)
            runs = [fb.expert_episode(adapter, task, expert, args.first_seed + e) for e in range(args.episodes)]
            hits = sum(r.success for r in runs)
            p = hits / args.episodes
            print(f"| {name} | {noise:g} | expert closed loop | {p:.3f} | "
                  f"{math.sqrt(p * (1 - p) / args.episodes):.3f} | {args.episodes} "
                  f"| {np.mean([r.duration_s for r in runs]):.2f} s simulated |", flush=True)
        if args.expert_only:
            continue
        wall = (time.perf_counter() - t0) / args.episodes
        p = sum(wins) / len(wins)
        se = math.sqrt(p * (1 - p) / len(wins))
        print(f"| {name} | {noise:g} | {args.goal_noise_cm:g} | {len(skills)} | {p:.3f} | {se:.3f} "
              f"| {wall:.2f} | {np.mean(sim):.1f} | {100 * adapter.overhead():.1f} % |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
