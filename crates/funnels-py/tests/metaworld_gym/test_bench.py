"""`python -m funnels.bench metaworld` on a tiny budget: the results folder in the layout of
crates/experiments, resuming after an interruption with identical results, the baselines on
the trainer's own evaluation episodes, and the worker pool giving the results of one process.
Runs in the Meta-World virtual environment (scripts/test-metaworld)."""

import os
import re
import shutil
import subprocess
import warnings

import numpy as np
import pytest

pytest.importorskip("metaworld.policies", reason="the Meta-World tests run in scripts/metaworld-env's venv")

import funnels  # noqa: E402
import funnels.bench as fb  # noqa: E402
import funnels.gym as fg  # noqa: E402

TASK = "drawer-open-v3"
TINY = fb.Protocol(exploration=2, training=1, checkpoint_every=1, evaluation=2, validation=1)


class Interrupt(Exception):
    pass


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "results"
    logs = []
    n = fb.run_metaworld([TASK], 1, out, protocol=TINY, log=logs.append)
    return out, logs, n


def test_the_results_folder_has_the_experiments_layout(finished):
    out, logs, n = finished
    assert n == 1
    run = out / "runs" / f"{TASK}-sawyer-contact_modes-run0"
    for f in ("state.ron", "model-checkpoint-0.ron", "model-checkpoint-1.ron", "timing.ron",
              "episodes.csv", "baselines.csv", "library.ron", "done"):
        assert (run / f).exists(), f
    exp = (out / "experiment.ron").read_text()
    assert re.search(r'tasks: \[\s*"drawer-open-v3",\s*\]', exp) and "robot: Sawyer" in exp
    assert "conditions: [\n        ContactModes," in exp and "reuse_radius: Some(0.5)" in exp
    assert "use_contact_modes: true" in exp  # FunnelParams.to_ron, the Rust serialisation
    lines = (out / "summary.csv").read_text().splitlines()
    assert lines[0] == ("task,robot,condition,policy,checkpoint,run,episodes,successes,success_rate,mean_time_s,"
                        "exploration,training,validation,probes,robot_time_h")
    policies = [(r.split(",")[3], r.split(",")[4]) for r in lines[1:]]
    assert policies == [("demo", "0"), ("mdp", "0"), ("validation", "0"), ("mdp_recovery", "1"),
                        ("validation", "1"), ("demo_retry", "0"), ("expert", "0")]
    t = funnels.Trainer.load(run / "state.ron")
    assert (run / "library.ron").read_text() == t.library_ron()
    assert t.done and [c["training_episodes"] for c in t.checkpoints] == [0, 1]
    demo_row = lines[1].split(",")
    assert demo_row[6] == "2" and float(demo_row[8]) == t.demonstration_success
    assert demo_row[10:] == ["0", "0", "0", "0", "0.000"]
    # The robot's executions at checkpoint 1: the exploration, one training episode and the
    # validations of checkpoints 0 and 1.
    cost = t.checkpoints[1]["robot_cost"]
    assert lines[4].split(",")[10:14] == [str(cost[k]) for k in ("exploration", "training", "validation", "probes")]
    assert cost["exploration"] == 2 and cost["training"] == 1
    assert cost["validation"] == sum(len(c["validation"]["episodes"]) for c in t.checkpoints)
    episodes = (run / "episodes.csv").read_text().splitlines()
    assert episodes[0] == "phase,checkpoint,episode,env_seed,end,success,duration_s,return,skills,generated"
    phases = [e.split(",")[0] for e in episodes[1:]]
    assert phases.count("exploration") == 2 and phases.count("evaluation") == 4
    first_eval = [e for e in episodes[1:] if e.startswith("evaluation")][0].split(",")
    assert int(first_eval[3]) == funnels.environment_seed(t.params.seed, "evaluation", 0)
    timing = (run / "timing.ron").read_text()
    assert re.search(r"physics_s:[0-9.]+", timing) and "probe_steps:" in timing
    report = (out / "report.md").read_text()
    assert f"| {TASK} | contact_modes | 1 | 2 |" in report
    assert any(m.endswith(" s)") and "EvaluateDemonstration" in m for m in logs)


def test_a_rerun_resumes_and_an_interrupted_run_finishes_identically(finished, tmp_path):
    out, _, _ = finished
    before = (out / "summary.csv").read_text()
    logs = []
    assert fb.run_metaworld([TASK], 1, out, protocol=TINY, log=logs.append) == 1
    assert (out / "summary.csv").read_text() == before
    assert not any("Explore" in m for m in logs)  # nothing ran again
    # Interrupted after its fourth step (an exception from the log stands for Ctrl-C), then
    # resumed by the same command: the same run, episode for episode.
    other = tmp_path / "interrupted"
    seen = []

    def stop(message):
        seen.append(message)
        if len(seen) == 5:  # the demonstration's summary, then four steps
            raise Interrupt

    with pytest.raises(Interrupt):
        fb.run_metaworld([TASK], 1, other, protocol=TINY, log=stop)
    name = f"runs/{TASK}-sawyer-contact_modes-run0"
    assert (other / name / "state.ron").exists() and not (other / name / "done").exists()
    fb.run_metaworld([TASK], 1, other, protocol=TINY, log=lambda m: None)
    assert (other / "summary.csv").read_text() == before
    for f in ("state.ron", "episodes.csv", "model-checkpoint-1.ron"):
        assert (other / name / f).read_text() == (out / name / f).read_text(), f
    assert (other / name / "baselines.csv").read_text() == (out / name / "baselines.csv").read_text()


def test_experiments_summarize_rebuilds_the_summary_from_the_folder(finished, tmp_path):
    """The Rust `experiments summarize` (FUNNELS_EXPERIMENTS, set by scripts/test-metaworld)
    reads the folder: the same summary.csv, the baselines' rows from runs/*/baselines.csv
    included, and a report with the scripted expert's column."""
    binary = os.environ.get("FUNNELS_EXPERIMENTS")
    if not binary:
        pytest.skip("FUNNELS_EXPERIMENTS names no experiments binary")
    out, _, _ = finished
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "summary.csv").unlink()
    (copy / "report.md").unlink()
    done = subprocess.run([binary, "summarize", str(copy)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (copy / "summary.csv").read_text() == (out / "summary.csv").read_text()
    report = (copy / "report.md").read_text()
    assert "| demo + retries | expert |" in report and "| contact_modes | expert | 1 |" in report, report


def test_another_experiment_in_the_same_folder_is_refused(finished):
    out, _, _ = finished
    with pytest.raises(ValueError, match="describes a different experiment.*first difference: `runs: 1,` here, `runs: 2,` asked"):
        fb.run_metaworld([TASK], 2, out, protocol=TINY, log=lambda m: None)


def test_the_baselines_face_the_trainers_evaluation_episodes(finished):
    out, _, _ = finished
    t = funnels.Trainer.load(out / "runs" / f"{TASK}-sawyer-contact_modes-run0" / "state.ron")
    warnings.simplefilter("ignore")
    setting = fb.METAWORLD_TASKS[TASK]
    adapter, task = fg.metaworld_adapter(TASK, setting.object_noise, fg.SkillParams(goal_noise_cm=1.0))
    skills = fg.metaworld_demonstration(adapter, task, report=None).skills
    # The demonstration open loop on environment_seed(seed, "evaluation", e) is the trainer's
    # demonstration baseline, episode for episode: the seeds are the trainer's.
    for e, record in enumerate(t.demonstration_baseline["episodes"]):
        _, (ok,) = fg.evaluate_demonstration(adapter, skills, 1, funnels.environment_seed(t.params.seed, "evaluation", e))
        assert ok == (record["end"] == "Goal")
    # A retry rule that never retries is the open-loop demonstration.
    never = fb.RetryRule(k=0)
    for e, record in enumerate(t.demonstration_baseline["episodes"]):
        b = fb.retry_demonstration(adapter, skills, funnels.environment_seed(t.params.seed, "evaluation", e), never)
        assert b.success == (record["end"] == "Goal")
        assert b.duration_s == pytest.approx(record["duration"])


def test_the_worker_pool_gives_the_results_of_one_process(finished, tmp_path):
    out, _, _ = finished
    pooled, logs = tmp_path / "pooled", []
    assert fb.run_metaworld([TASK], 1, pooled, protocol=TINY, workers=2, log=logs.append) == 1
    name = f"runs/{TASK}-sawyer-contact_modes-run0"
    for f in ("summary.csv", f"{name}/state.ron", f"{name}/episodes.csv", f"{name}/baselines.csv",
              f"{name}/model-checkpoint-1.ron"):
        assert (pooled / f).read_text() == (out / f).read_text(), f
    # The pool ran the exploration, the demonstration baseline, the validations and the
    # evaluations; every one of their episodes was served as the worker ran it (the deployed
    # model was guessed right), and only the training episode ran here.
    last = [m for m in logs if "pool:" in m][-1]
    served, replayed, live = map(int, re.search(r"pool: (\d+) served, (\d+) replayed, (\d+) live", last).groups())
    assert (served, replayed, live) == (2 + 2 + 2 * (1 + 2), 0, TINY.training)
    assert "threads:2" in (pooled / name / "timing.ron").read_text()


def test_bad_settings_are_refused_naming_them():
    with pytest.raises(ValueError, match=r"Protocol.evaluation = 1000000000000: must be an integer in \[1, 100000\]"):
        fb.Protocol(evaluation=10**12)
    with pytest.raises(ValueError, match="Protocol.exploration = -1"):
        fb.Protocol(exploration=-1)
    with pytest.raises(ValueError, match="RetryRule.k = -1"):
        fb.RetryRule(k=-1)
    with pytest.raises(ValueError, match="RetryRule.tolerance_cm = nan"):
        fb.RetryRule(tolerance_cm=float("nan"))
    with pytest.raises(ValueError, match="runs = 0"):
        fb.run_metaworld([TASK], 0, "unused", log=lambda m: None)
    with pytest.raises(ValueError, match="task 'reach-v3': no noise setting"):
        fb.run_metaworld(["reach-v3"], 1, "unused", log=lambda m: None)
    with pytest.raises(ValueError, match="workers = 0"):
        fb.run_metaworld([TASK], 1, "unused", workers=0, log=lambda m: None)
    with pytest.raises(ValueError, match="condition 'modes'"):
        fb.run_metaworld([TASK], 1, "unused", conditions=["modes"], log=lambda m: None)
    assert fb.main(["metaworld", "--tasks", TASK, "--runs", "0", "--out", "unused"]) == 2


def test_the_report_pairs_the_learned_policy_with_the_baselines():
    rows = [fb.SUMMARY_HEADER]
    for run, (demo, retry, mdp, final) in enumerate([(0.5, 0.6, 0.7, 0.9), (0.6, 0.8, 0.7, 0.8)]):
        for policy, ckpt, rate in [("demo", 0, demo), ("mdp", 0, mdp), ("mdp_recovery", 25, 0.1),
                                   ("mdp_recovery", 50, final), ("demo_retry", 0, retry), ("expert", 0, 1.0)]:
            rows.append(f"t,sawyer,contact_modes,{policy},{ckpt},{run},10,0,{rate:.4f},1.000")
    text = fb.report("\n".join(rows))
    line = [s for s in text.splitlines() if s.startswith("| t |")][0]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[:4] == ["t", "contact_modes", "2", "10"]
    assert cells[4:9] == ["55.0 ± 7.1", "70.0 ± 14.1", "100.0 ± 0.0", "70.0 ± 0.0", "85.0 ± 7.1"]
    assert cells[9] == "+15.0 (se 5.0)" and cells[10] == "+15.0 (se 15.0)" and cells[11] == "+30.0 (se 10.0)"
    np.testing.assert_equal(len(cells), 12)
