"""Learning curves under the two dynamics fits, side by side, for in-hand rotation and pickup.

    python bench/bench_fits.py [--seeds 0 1 2] [--rotation cw ccw] [--pickup teleop commands]
                               [--iterations 15 10] [--out DIR]

Every run learns in process twice with the same seeds and samples' noise:

* `selected`: the shipped learner. Each update's fit lowers the prior's weight until the fit
  predicts its samples' spread within `dynamics.max_model_spread`, and an iterate worse than
  the best by more than `step_size.reject_above_se` standard errors is not updated from;
* `full prior`: the prior at full weight in every fit, and every iterate updated from
  (`max_model_spread: 0`, `reject_above_se: 0`).

Rotation runs are `bench_rotation.py`'s (shipped configuration, 5 samples, sigma = 2); pickup
runs are `bench_pickup.py`'s, from the 0 deg demonstration, with each `--pickup` initialization.
It prints each curve (rotation: final angle error in deg; pickup: mean cost), the fraction of
updates whose fit is within 10x its samples' spread, and plots both settings' mean curves in
docs/img/learning_curves_fits.png.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from adroit_learner_node.parallel import process_pool, worker_count
from results import recorded

FIGURE = Path(__file__).resolve().parents[1] / "docs" / "img" / "learning_curves_fits.png"
FITS = ("selected", "full prior")


def with_fits(config, fits: str):
    """`config` as shipped ("selected") or with the prior at full weight and no rejection ("full prior")."""
    if fits == "selected":
        return config
    return replace(config, dynamics=replace(config.dynamics, max_model_spread=0.0),
                   step_size=replace(config.step_size, reject_above_se=0.0))


def learn(task: str, variant: str, fits: str, seed: int, iterations: int, out: str) -> dict:
    """One run; returns its curve and the model spreads of its updates."""
    from adroit_learner_node.demo.operator import demonstrate
    from adroit_learner_node.inprocess import InProcessSampleSource
    from adroit_learner_node.run import LearningRun, RunSettings
    from adroit_learner_node.tasks import make_task, pickup, task_config

    started = time.perf_counter()
    run_dir = Path(out) / f"{task}-{variant}-{fits.replace(' ', '_')}-seed{seed}"
    if task == "rotation":
        spec, config, initial, init = make_task("rotation", variant), task_config("rotation"), None, "teleop"
    else:
        demo = demonstrate(0.0)
        spec, config, init = make_task("pickup", "demo", demo=demo), pickup.learner_config(), variant
        initial = pickup.demo_learner(with_fits(config, fits), spec, demo, variant)
    source = InProcessSampleSource(spec.sim, spec.layout)
    # sigma = 2 (the default) as in bench_rotation.py and bench_pickup.py.
    settings = RunSettings(iterations, 5, seed, run_dir, demo_init=init)
    try:
        rows = LearningRun(spec, source, settings, with_fits(config, fits), initial=initial).run()
    finally:
        source.close()
    measure = "final_object_angle_error_deg" if task == "rotation" else "cost_mean"
    return {"task": task, "variant": variant, "fits": fits, "seed": seed, "wall_s": time.perf_counter() - started,
            "curve": [r[measure] for r in rows], "success": [r["success_rate"] for r in rows],
            "spread": [r.get("model_spread") for r in rows if r.get("model_spread") is not None]}


def within_10(spreads: list[float]) -> str:
    s = np.asarray(spreads, float)
    return f"{np.mean(s <= 10) * 100:.0f} % of {len(s)} updates, median {np.median(s):.3g}" if len(s) else "no updates"


def plot(results: list[dict], groups: list[tuple[str, str]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(groups), figsize=(4 * len(groups), 3.4), squeeze=False)
    for ax, (task, variant) in zip(axes[0], groups):
        for fits, style in zip(FITS, ("o-", "s--")):
            curves = np.array([r["curve"] for r in results if (r["task"], r["variant"], r["fits"]) == (task, variant, fits)])
            mean, lo, hi = curves.mean(0), curves.min(0), curves.max(0)
            ax.plot(range(len(mean)), mean, style, label=fits, markersize=3)
            ax.fill_between(range(len(mean)), lo, hi, alpha=0.2)
        ax.set_title(f"{task} {variant}", fontsize=9)
        ax.set_xlabel("iteration")
        ax.set_ylabel("final angle error (deg)" if task == "rotation" else "mean cost per episode")
        ax.legend(fontsize=8)
    fig.suptitle("mean over seeds (band: min to max)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--rotation", nargs="*", default=["cw", "ccw"], help="rotation variants")
    parser.add_argument("--pickup", nargs="*", default=["teleop", "commands"], help="pickup initializations")
    parser.add_argument("--iterations", nargs=2, type=int, default=[15, 10], metavar=("ROTATION", "PICKUP"))
    parser.add_argument("--out", default=None, help="run directories (default: a fresh temporary directory)")
    args = parser.parse_args()
    out = args.out or tempfile.mkdtemp(prefix="bench_fits_")
    groups = [("rotation", v) for v in args.rotation] + [("pickup", v) for v in args.pickup]
    jobs = [(task, variant, fits, seed, args.iterations[task == "pickup"], out)
            for task, variant in groups for seed in args.seeds for fits in FITS]
    print(f"{len(jobs)} runs in {out}", flush=True)
    start, results = time.monotonic(), []
    with process_pool(worker_count(len(jobs))) as pool:
        for future in [pool.submit(learn, *job) for job in jobs]:
            r = future.result()
            results.append(r)
            print(f"{r['task']:8s} {r['variant']:8s} {r['fits']:10s} seed {r['seed']}: "
                  + " ".join(f"{x:.1f}" for x in r["curve"]) + f" | last success {r['success'][-1]:.1f}"
                  + f" | {r['wall_s']:.0f} s", flush=True)
    for task, variant in groups:
        for fits in FITS:
            mine = [r for r in results if (r["task"], r["variant"], r["fits"]) == (task, variant, fits)]
            last = np.array([r["curve"][-1] for r in mine])
            print(f"{task} {variant}, {fits}: last iteration {last.mean():.1f} (seeds {', '.join(f'{x:.1f}' for x in last)}); "
                  f"fits within 10x: {within_10(sum((r['spread'] for r in mine), []))}")
    for fits in FITS:
        print(f"all runs, {fits}: fits within 10x: "
              f"{within_10(sum((r['spread'] for r in results if r['fits'] == fits), []))}")
    plot(results, groups, FIGURE)
    print(f"done in {time.monotonic() - start:.0f} s; {out}; plot {FIGURE.relative_to(FIGURE.parents[2])}")


if __name__ == "__main__":
    with recorded("bench_fits"):
        main()
