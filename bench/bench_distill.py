"""Network training (distillation): time and validation loss of the shipped recipe beside a reference one.

    python bench/bench_distill.py --study DIR [--networks nn_blind_touch ...] [--trials 100]
                                  [--device auto|cpu|cuda] [--workers W]

DIR is a generalization study (`adroit generalize --out DIR`) whose first three stages are done:
each condition's `local.npz` and `samples.npz` are the networks' data. For every network named
(default: the blind network with touch, the paper's figure 18), the bench trains its first
training seed twice on the same data, on the CPU, one after the other in this process:

* `reference`: Adam at a constant step of 1e-3 in batches of 256, up to 60 epochs, stopping
  after 8 epochs without a better validation loss (the usual recipe of behavior cloning);
* `shipped`: `distill.DistillConfig`'s defaults (larger batches, a cosine-decayed step, fewer
  epochs), with the study's `max_epochs`.

It prints, per network and recipe, the epochs run, the wall time, the best validation loss
(normalized-input MSE, valve units^2) and the shipped recipe's ratios to the reference. Then each
network runs `--trials` closed-loop trials on the study's random headings (the same headings and
seeds for both recipes: a paired comparison). With a GPU that torch sees (or `--device cuda`),
the shipped recipe is also trained there. Writes results/bench_distill.txt.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import threadpoolctl

from adroit_learner_node.generalize import distill as ds, stages, trials as tr
from adroit_learner_node.generalize.figures import rate
from adroit_learner_node.generalize.plan import StudyPlan
from adroit_learner_node.generalize.settings import NetworkSpec, StudySettings
from adroit_msgs_py.layout import HAND_OBJECT
from adroit_policy_node.policy_files import save_policy
from results import recorded

REFERENCE = {"batch_size": 256, "learning_rate": 1e-3, "lr_schedule": "constant", "max_epochs": 60, "patience": 8}
"""The reference recipe's settings (`DistillConfig` fields)."""


def study_plan(out: Path) -> StudyPlan:
    """The plan of the study in `out`, from the settings its study.json echoes."""
    info = out / "study.json"
    if not info.exists():
        raise SystemExit(f"--study {out}: no study.json; run `adroit generalize --out {out}` first")
    settings = json.loads(info.read_text())["config"]["settings"]
    missing = [str(p) for i in range(settings["conditions"])
               for p in (out / "conditions" / f"c{i:02d}" / "samples.npz",) if not p.exists()]
    if missing:
        raise SystemExit(f"--study {out}: the networks' data is not there yet ({missing[0]} and "
                         f"{len(missing) - 1} more); let the study finish its stage 3")
    nets = tuple(NetworkSpec(**n) for n in settings.pop("networks"))
    return StudyPlan(StudySettings(out=out, networks=nets, resume=True, **settings))


def train_once(data: ds.Dataset, config: ds.DistillConfig, device: str) -> tuple[object, ds.TrainReport, float]:
    started = time.perf_counter()
    module, mean, std, report = ds.train(data, config, device)
    seconds = time.perf_counter() - started
    from adroit_policy_node.nn_policy import policy_from_module

    return policy_from_module(module, mean, std, config.selector), report, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--study", type=Path, required=True, metavar="DIR")
    parser.add_argument("--networks", nargs="+", default=["nn_blind_touch"])
    parser.add_argument("--trials", type=int, default=100, help="closed-loop trials per network")
    parser.add_argument("--device", choices=ds.DEVICES, default="auto", help="where the GPU column trains")
    parser.add_argument("--workers", type=int, default=tr.default_workers())
    args = parser.parse_args()
    plan = study_plan(args.study)
    nets = {n.name: n for n in plan.s.networks}
    unknown = [n for n in args.networks if n not in nets]
    if unknown:
        raise SystemExit(f"--networks: {unknown} not in the study's networks {sorted(nets)}")
    gpu = str(ds.resolve_device(args.device)) == "cuda"
    threadpoolctl.threadpool_limits(1)
    pairs = tuple((plan.path(i, "samples.npz"), plan.path(i, "local.npz")) for i in range(plan.s.conditions))
    samples, policies, _ = stages.training_data(pairs, plan.s.network_samples)
    with recorded("bench_distill"), tempfile.TemporaryDirectory() as tmp:
        print(f"study {args.study}: {len(samples)} episodes of {plan.s.conditions} local policies, "
              f"{plan.s.nn_augment} augmented copies per step; one training (seed 0) per network and recipe, "
              "1 CPU thread")
        print(f"{'network':16s} {'recipe':10s} {'device':6s} {'epochs':>6s} {'seconds':>8s} {'s/epoch':>8s} "
              f"{'best val':>10s} {'time x':>7s} {'val x':>6s}")
        trained: dict[tuple[str, str], Path] = {}
        for name in args.networks:
            shipped = plan.distill_config(nets[name], 0)
            started = time.perf_counter()
            data = ds.build_dataset(samples, policies, HAND_OBJECT, shipped.selector)
            data = ds.augment_dataset(data, samples, policies, HAND_OBJECT, shipped.augment, shipped.augment_scale,
                                      shipped.seed)
            print(f"{name:16s} data: {len(data.inputs)} rows x {data.inputs.shape[1]} inputs in "
                  f"{time.perf_counter() - started:.1f} s")
            runs = [("reference", replace(shipped, **REFERENCE), "cpu"), ("shipped", shipped, "cpu")]
            if gpu:
                runs.append(("shipped", shipped, "cuda"))
            base = None
            for recipe, config, device in runs:
                policy, report, seconds = train_once(data, config, device)
                epochs = len(report.val_loss)
                base = base or (seconds, report.best_val_loss)
                print(f"{name:16s} {recipe:10s} {device:6s} {epochs:6d} {seconds:8.1f} {seconds / epochs:8.2f} "
                      f"{report.best_val_loss:10.3e} {base[0] / seconds:7.2f} {report.best_val_loss / base[1]:6.3f}")
                path = Path(tmp) / f"{name}-{recipe}-{device}.npz"
                save_policy(path, policy)
                trained[(name, f"{recipe} {device}")] = path
        angles = plan.random_angles[:args.trials]
        print(f"\nclosed loop: {len(angles)} trials on the study's random headings, the same for every network")
        with tr.TrialPool(args.workers) as pool:
            for (name, recipe), path in trained.items():
                rows = pool.map(tr.run_trial, list(plan.specs(path, angles, plan.seed0(0), plan.s.init_noise, None)))
                print(f"{name:16s} {recipe:14s} success {rate(rows) * 100:5.1f} % "
                      f"({int(np.sum([r['success'] for r in rows]))}/{len(rows)})")


if __name__ == "__main__":
    main()
