"""Local policies in the generalization study's ten cells: replay, start and learned, per cell.

    python bench/bench_local.py [--init teleop commands] [--trials 40] [--seed 0] [--kl-step K]
                                [--variance V] [--workers 2] [--out DIR]

For each initialization and each condition of the default study (its headings, its learning
settings, its cell trials' headings and seeds, the first --trials of them): the demonstration's
open-loop replay, the controller the learning starts from (`--init`), and the local policy
learned from it (10 iterations of 5 samples over the cell), each in the condition's cell.
It also prints how the dynamics fits behaved over all updates: `model_spread` of the fit used,
that of the fit with the prior at full weight, and how often an update started from an earlier,
better iterate. `--kl-step` replaces the study's KL budget per step and `--variance` the first
controller's exploration variance (`kl_step`, `local_variance`). The figures go to
results/bench_local.txt, named further by the one `--init` measured and the settings replaced
(results/bench_local_commands_kl1_var0.001.txt).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from adroit_learner_node.demo.replay import replay_policy
from adroit_learner_node.generalize import trials as tr
from adroit_learner_node.generalize.figures import rate
from adroit_learner_node.generalize.plan import StudyPlan, read_jsonl
from adroit_learner_node.generalize.stages import atomic_policy
from adroit_learner_node.generalize.settings import load_settings
from adroit_learner_node.generalize.study import measure_cell
from adroit_learner_node.tasks import pickup
from results import recorded


def measure(job: tuple[str, int, int, int, Path, dict]) -> dict:
    """Condition i under initialization `init`: the three success rates and the run's rows."""
    init, i, trials, seed, out, changed = job
    overrides = {"seed": seed, "trials": trials, "local_init": init, "videos": 0, **changed}
    settings = load_settings(None, overrides, out=out / init, workers=1)
    cell = measure_cell(settings, i, learn=True)
    plan = StudyPlan(settings)
    atomic_policy(plan.path(i, "replay.npz"), replay_policy(tr.load_demo_npz(plan.path(i, "demo.npz"))))
    with tr.TrialPool(1) as pool:
        replay = pool.map(tr.run_trial, plan.cell_evaluation("fig12a_demo", i).specs)
    rows = read_jsonl(plan.path(i, "run") / "metrics.jsonl")
    return {"init": init, "condition": i, "heading_deg": cell.heading_deg, "demo_success": cell.demo_success,
            "replay": rate(replay), "start": cell.success("fig12c_start"), "learned": cell.success("fig12b_local"),
            "runs": [{k: r.get(k) for k in ("iteration", "model_spread", "full_prior_spread", "prior_weight", "update_from",
                                            "returned_iteration", "cost_mean")} for r in rows]}


def spread_line(name: str, spreads: list[float]) -> str:
    s = np.array([np.inf if v is None else v for v in spreads], float)
    return (f"  {name}: {np.mean(s <= 10) * 100:.0f} % of {len(s)} updates <= 10, median {np.median(s):.3g}, "
            f"max {np.max(s):.3g}")


def arguments() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--init", nargs="+", choices=pickup.DEMO_INITS, default=list(pickup.DEMO_INITS))
    parser.add_argument("--trials", type=int, default=40, help="cell trials per evaluation (the study: 100)")
    parser.add_argument("--seed", type=int, default=0, help="study seed")
    parser.add_argument("--kl-step", type=float, default=None, help="KL budget per step (default: the study's)")
    parser.add_argument("--variance", type=float, default=None,
                        help="the first controller's exploration variance (default: the study's)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="a new directory (default: a fresh temporary one)")
    return parser


def main(args) -> None:
    out = args.out or Path(tempfile.mkdtemp(prefix="bench_local_"))
    start = time.monotonic()
    settings = load_settings(None, {}, out=out)
    changed = changed_settings(args)
    jobs = [(init, i, args.trials, args.seed, out, changed) for init in args.init
            for i in range(settings.conditions)]
    print(f"{len(jobs)} cells x {args.trials} trials each, study seed {args.seed}, "
          f"KL step {changed.get('kl_step', settings.kl_step)}, "
          f"variance {changed.get('local_variance', settings.local_variance):g}, in {out}", flush=True)
    with ProcessPoolExecutor(args.workers) as pool:
        results = []
        for r in pool.map(measure, jobs):
            results.append(r)
            print(f"{r['init']:8s} c{r['condition']:02d} {r['heading_deg']:+6.1f} deg: replay {r['replay']:.0%}, "
                  f"start {r['start']:.0%}, learned {r['learned']:.0%}", flush=True)
    for init in args.init:
        mine = [r for r in results if r["init"] == init]
        print(f"{init}: mean over cells: replay {np.mean([r['replay'] for r in mine]):.1%}, "
              f"start {np.mean([r['start'] for r in mine]):.1%}, learned {np.mean([r['learned'] for r in mine]):.1%}")
        runs = [row for r in mine for row in r["runs"]]
        print(spread_line("model_spread of the fits used", [row["model_spread"] for row in runs]))
        print(spread_line("model_spread at the prior's full weight", [row["full_prior_spread"] for row in runs]))
        restarts = sum(row["update_from"] not in (None, row["iteration"]) for row in runs)
        print(f"  updates from an earlier, better iterate: {restarts} of {len(runs)}")
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    print(f"done in {time.monotonic() - start:.0f} s; {out}")


def changed_settings(args) -> dict:
    """The study settings `--kl-step` and `--variance` replace."""
    changed = {"kl_step": args.kl_step, "local_variance": args.variance}
    return {k: v for k, v in changed.items() if v is not None}


def results_name(args) -> str:
    """bench_local, with _INIT when one initialization is measured, and _klK and _varV for the
    settings replaced."""
    inits = "".join(f"_{init}" for init in args.init) if len(args.init) == 1 else ""
    return "bench_local" + inits + "".join(f"_{short}{v:g}" for short, v in (("kl", args.kl_step),
                                                                              ("var", args.variance)) if v is not None)


if __name__ == "__main__":
    options = arguments().parse_args()
    with recorded(results_name(options)):
        main(options)
