"""One Meta-World task trained with `funnels.Trainer` through `funnels.gym` (docs/GYM.md):
the task's scripted expert is recorded, cut into straight-line skills, checked open loop,
then the trainer explores, trains with recovery skills and evaluates.

    python examples/python/metaworld_task.py --task drawer-open-v3 --object-noise 1.0
    python examples/python/metaworld_task.py --exploration 2 --training 1 --evaluation 1  # tiny

Needs `scripts/metaworld-env` (or `pip install "metaworld>=3.1,<3.2" packaging` and
`pip install ./crates/funnels-py`).
"""

import argparse
import warnings

import funnels
import funnels.gym as fg

ap = argparse.ArgumentParser(description="funnels on one Meta-World task")
ap.add_argument("--task", default="drawer-open-v3")
ap.add_argument("--object-noise", type=float, default=1.0, help="fraction of Meta-World's range")
ap.add_argument("--goal-noise-cm", type=float, default=1.0)
ap.add_argument("--exploration", type=int, default=50)
ap.add_argument("--training", type=int, default=50)
ap.add_argument("--evaluation", type=int, default=50)
ap.add_argument("--seed", type=int, default=1)
args = ap.parse_args()
warnings.simplefilter("ignore")  # the experts' "Constant(s) may be too high"

adapter, task = fg.metaworld_adapter(
    args.task, args.object_noise, fg.SkillParams(goal_noise_cm=args.goal_noise_cm))
demo = fg.metaworld_demonstration(adapter, task, episodes=20)  # prints its success
params = funnels.TrainerParams(
    seed=args.seed, exploration_episodes=args.exploration, training_episodes=args.training,
    checkpoint_every=max(1, args.training // 2), evaluation_episodes=args.evaluation,
    validation_episodes=0)
trainer = funnels.Trainer(params, demo.trainer_demonstration())


def progress(event):
    if event["event"] == "checkpoint_evaluated":
        d = event["data"]
        print(f"after {d['training_episodes']} training episodes: success {d['success_rate']:.2f}",
              flush=True)


trainer.run(adapter, progress=progress)
print(f"demonstration (trainer's baseline): {trainer.demonstration_success:.3f}")
print(f"success curve: {trainer.success_curve()}")
print(f"{len(trainer.skills) - len(demo.skills)} recovery skills; adapter overhead "
      f"{100 * adapter.overhead():.1f} % of env.step time")
