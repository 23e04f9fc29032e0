"""The study's figures, tables, ``report.md`` and ``summary.json``, from the evaluation files.

Every number comes from the ``evals/`` files and the networks' training
reports, so the report can be rebuilt from a finished study directory. The
paper gives numbers only for figure 15 (nearest neighbor, 90.8 %) and figure
18 (blind 6x150 network with touch, 74 %); for the others the report quotes its
qualitative statements.
"""

from __future__ import annotations

import json
from dataclasses import fields

import numpy as np

from adroit_msgs_py.layout import HAND_OBJECT
from adroit_learner_node.generalize import figures as fg
from adroit_learner_node.generalize import stats
from adroit_learner_node.generalize import trials as tr
from adroit_learner_node.generalize.plan import BLIND_NETWORK, NEAREST_NEIGHBOR, StudyPlan, named_conditions
from adroit_learner_node.outputs import atomic_write_text


PAPER_NEAREST = 0.908
"""Paper figure 15: nearest-neighbor success on random rod orientations."""
ISSUE_TARGETS = {"nn_blind_touch": ">= 74 %, aiming >= 90 %", "nn_small": "clearly below nn_blind_touch"}
"""The issue's targets for the networks, by name."""


START_NAMES = {"teleop": "teleop law", "commands": "noisy replay"}
"""What the local policies' first controller is called in the report, by `StudySettings.local_init`."""
START_TEXT = {"teleop": "teleop law of its demonstration (`pickup.teleop_controller`)",
              "commands": "demonstration's commands with the learner's first noise (the paper's initialization)"}


def _label(study: StudyPlan, i: int) -> str:
    return f"c{i:02d} ({study.angles[i]:+.0f}°)"


def condition_figures(study: StudyPlan, sections: list[str]) -> dict:
    """Figures 12a, 12b, 12c (the learner's start), 13, 14 and their tables; returns per-condition rates."""
    n, out = study.s.conditions, study.out
    start = START_NAMES[study.s.local_init]
    groups = {"fig12a_demo": "demonstration", "fig12b_local": "local policy", "fig12c_start": start,
              "fig14_local_range": "local policy"}
    res = {g: [study.results(g, f"c{i:02d}") for i in range(n)] for g in groups}
    span = (-study.s.span_deg / 2, study.s.span_deg / 2)
    for g, title, xlim in (("fig12a_demo", "Fig. 12a: demonstrations (open-loop replay) in their neighborhood", None),
                           ("fig12b_local", "Fig. 12b: local policies in their neighborhood", None),
                           ("fig12c_start", f"Beside fig. 12b: the {start}s the local policies start from", None),
                           ("fig14_local_range", "Fig. 14: local policies over the whole range", span)):
        panels = [(_label(study, i), res[g][i], [study.angles[i]]) for i in range(n)]
        fg.plot_map_grid(panels, out / "figures" / f"{g}.png", title, xlim)
    rates = {g: [fg.rate(r) for r in res[g]] for g in groups}
    costs = {g: [fg.mean_cost(r) for r in res[g]] for g in groups}
    labels = [_label(study, i) for i in range(n)]
    fg.plot_comparison(labels, {"demonstration": (rates["fig12a_demo"], costs["fig12a_demo"]),
                                f"{start} (learner's start)": (rates["fig12c_start"], costs["fig12c_start"]),
                                "local policy": (rates["fig12b_local"], costs["fig12b_local"])},
                       out / "figures" / "fig13_demo_vs_local.png",
                       f"Fig. 13: demonstrations, {start}s (the start) and local policies in their neighborhood")
    rows = [[labels[i], fg.pct(rates["fig12a_demo"][i]), _c(costs["fig12a_demo"][i]),
             fg.pct(rates["fig12c_start"][i]), _c(costs["fig12c_start"][i]),
             fg.pct(rates["fig12b_local"][i]), fg.pct(fg.held_rate(res["fig12b_local"][i])),
             _c(costs["fig12b_local"][i]), fg.pct(rates["fig14_local_range"][i])] for i in range(n)]
    table = fg.markdown_table(["condition", "demo, own neighborhood", "demo cost", f"{start} (start), own",
                               "start cost", "local, own neighborhood", "local, lifted and held at any angle",
                               "local cost", "local, whole range"], rows)
    atomic_write_text(out / "tables" / "conditions.md", table)
    trials = study.s.trials
    sections.append(
        "## Local policies (paper figures 12, 13, 14)\n\n"
        f"Each condition's demonstration (open-loop replay) and local policy ({study.s.iterations} iterations "
        f"from it, {learning_episodes(study)}), {trials} trials each at headings uniform within ±{study.half_cell:g}° of the condition "
        f"(figs. 12, 13), and each local policy on {trials} headings uniform over the whole range (fig. 14). "
        "Paper: most demonstrations succeed at their own angle but brittlely; learning widens every "
        "condition's success region up to its neighbors'; no local policy covers the range (no single "
        "numbers given). Ours, beside fig. 12b: the controller each local policy's learning starts from, "
        f"the {START_TEXT[study.s.local_init]} (`local_init: {study.s.local_init}`) with the same headings and seeds, "
        "so the table separates what the start's feedback gives from what learning adds.\n\n"
        "![](figures/fig12a_demo.png)\n\n![](figures/fig12c_start.png)\n\n![](figures/fig12b_local.png)\n\n"
        "![](figures/fig13_demo_vs_local.png)\n\n"
        "![](figures/fig14_local_range.png)\n\n" + table)
    return rates


def _c(cost: float | None) -> str:
    return "—" if cost is None else f"{cost:.3g}"


def global_figures(study: StudyPlan, sections: list[str], random: dict[str, list[dict]]) -> None:
    """Figures 15 and 17-20 from `random`, the trial rows on random orientations by policy name."""
    out, span = study.out, (-study.s.span_deg / 2, study.s.span_deg / 2)
    entries = [(NEAREST_NEIGHBOR, "15", "nearest neighbor (full state: tube orientation)", PAPER_NEAREST,
                "90.8 %")]
    entries += [(n.name, n.paper_figure, f"{n.hidden_layers}x{n.width}, inputs {study.selector(n)}", n.paper_success,
                 n.paper_note) for n in study.s.networks]
    rows, text = [], []
    for name, fig, what, paper, note in entries:
        res = random[name]
        path = out / "figures" / f"fig{fig}_{name}.png"
        fg.plot_map_grid([(what, res, study.angles)], path, f"Fig. {fig}: {name} on random orientations", span)
        rows.append([f"fig. {fig}", name, what, fg.pct(fg.rate(res)), _ci(stats.rows_interval(res)),
                     fg.pct(fg.held_rate(res)), note])
        text.append(f"![](figures/{path.name})")
    table = fg.markdown_table(["paper figure", "policy", "what", "ours (random orientations)", "95 % interval",
                               "ours, lifted and held at any angle", "paper"], rows)
    atomic_write_text(out / "tables" / "global_policies.md", table)
    sections.append(
        "## Global policies on random orientations (paper figures 15, 17-20)\n\n"
        f"{study.s.trials} headings uniform over ±{study.s.span_deg / 2:g}° (the same headings and initial-state "
        "seeds for every policy); black lines mark the conditions. Success is the paper's rule for these "
        "figures (section 8.1: stationary, both ends lifted, along x; ours: within 20° of x); the second "
        "column counts a tube lifted and held at any angle, section 7.1's \"lifted\".\n\n"
        + "\n\n".join(text) + "\n\n" + table)


def failures_by_cell(study: StudyPlan, sections: list[str], random: dict[str, list[dict]], parts: int = 2) -> dict:
    """Each policy's failures on random orientations in each of `parts` equal parts of every
    condition's cell (`stats.by_part`); returns the summary's record of them."""
    cells = stats.cell_parts(study.s.conditions, study.s.span_deg, parts)
    counts = {name: stats.by_part(rows, study.s.conditions, study.s.span_deg, parts) for name, rows in random.items()}
    table = fg.markdown_table(["headings (deg)", "condition", *random],
                              [[f"{c.lo_deg:+g} to {c.hi_deg:+g}", f"c{c.condition:02d} ({study.angles[c.condition]:+.0f}°)",
                                *(f"{counts[name][j][0]} of {counts[name][j][1]}" for name in random)]
                               for j, c in enumerate(cells)])
    atomic_write_text(study.out / "tables" / "failures_by_cell.md", table)
    sections.append(
        "## Where the policies fail on random orientations\n\n"
        f"Failures of the trials above in each {'half' if parts == 2 else f'1/{parts}'} of every condition's cell "
        "(a cell: the headings nearest its condition, those nearest neighbor gives that condition's local policy), "
        "by requested heading. Over several studies: `adroit stats DIR ... --parts 2`.\n\n" + table)
    return {"parts": [[c.lo_deg, c.hi_deg] for c in cells],
            "failures_trials": {name: [list(c) for c in counts[name]] for name in random}}


VIDEO_POLICIES = (NEAREST_NEIGHBOR, BLIND_NETWORK)
"""The policies whose rollouts the report shows as videos, side by side on the same trials."""


def rollout_videos(study: StudyPlan, sections: list[str], random: dict[str, list[dict]]) -> list[dict]:
    """Videos of evaluated trials: `VIDEO_POLICIES` on the random-orientation trials nearest the first
    `StudySettings.videos` named conditions' headings, the same trials for each.

    Each episode is run again from its trial's spec in this process (`trials.trial_states`) and
    rendered; its outcome is recorded beside the evaluation's, which it equals on the machine that
    ran the study. Videos already in ``videos/`` are kept (a resumed study renders only new ones).
    A machine that cannot render (no OpenGL) gets the report without the missing videos and a
    section saying why; nothing else depends on them. Returns one record per video.
    """
    names = [n for n in VIDEO_POLICIES if n in random]
    if study.s.videos == 0 or not names or not random[names[0]]:
        return []
    rows0 = random[names[0]]
    targets = [study.angles[i] for i in named_conditions(study.s.conditions)][:study.s.videos]
    picks = sorted({min(range(len(rows0)), key=lambda k: abs(rows0[k]["yaw_deg"] - a)) for a in targets},
                   key=lambda k: rows0[k]["yaw_deg"])
    for k in picks:
        for name in names:
            if stats.trial_key(random[name][k]) != stats.trial_key(rows0[k]):
                raise AssertionError(f"random trial {k}: {name} and {names[0]} played different trials")
    spec_fields = [f.name for f in fields(tr.TrialSpec)]
    videos, lines, failure = [], [], None
    (study.out / "videos").mkdir(exist_ok=True)
    for k in picks:
        cells = []
        for name in names:
            row = random[name][k]
            path = study.out / "videos" / f"{name}_trial{k:03d}_{row['yaw_deg']:+.0f}deg.mp4"
            record_path = path.with_suffix(".json")
            if not (path.exists() and record_path.exists()):
                if failure is not None:
                    cells.append("not rendered")
                    continue
                spec = tr.TrialSpec(**{**{f: row[f] for f in spec_fields}, "policy": str(study.net_policy(name))})
                again, states = tr.trial_states(spec)
                part = path.with_name(path.stem + ".part.mp4")
                try:
                    from adroit_sim_node.render import render_states

                    render_states(states, HAND_OBJECT, "pickup", part)
                except Exception as exc:  # noqa: BLE001 - no renderer here must not cost the study its report
                    failure = f"{type(exc).__name__}: {exc}"
                    part.unlink(missing_ok=True)
                    cells.append("not rendered")
                    continue
                part.replace(path)
                atomic_write_text(record_path, json.dumps({"replayed_success": bool(again["success"])}) + "\n")
            replayed = json.loads(record_path.read_text())["replayed_success"]
            videos.append({"policy": name, "trial": k, "yaw_deg": row["yaw_deg"], "success": bool(row["success"]),
                           "replayed_success": replayed, "file": f"videos/{path.name}"})
            verdict = "picked up" if row["success"] else "failed"
            if replayed != bool(row["success"]):
                verdict += f" (re-run: {'picked up' if replayed else 'failed'})"
            cells.append(f"[{verdict}](videos/{path.name})")
        lines.append([f"{rows0[k]['yaw_deg']:+.1f}° (trial {k})", *cells])
    table = fg.markdown_table(["tube heading", *names], lines)
    missing = ("" if failure is None else
               f"**Some videos could not be rendered on this machine** ({failure}); every other result is "
               "unaffected, and `--resume` where MuJoCo can render (`MUJOCO_GL=egl`) adds them.\n\n")
    sections.append(
        "## Rollouts (videos)\n\n" + missing +
        f"{' and '.join(names)} on the same random-orientation trials, those nearest the headings of "
        f"{len(targets)} named conditions; each episode is run again from its trial's spec and rendered "
        "(6 s at 20 Hz). A re-run that ends otherwise than the evaluation says so in the table.\n\n" + table)
    return videos


def random_results(study: StudyPlan) -> dict[str, list[dict]]:
    """Trial rows on random orientations by policy name: nearest neighbor, the networks, and the
    best local policy (its figure 14 rows: the same headings and seeds)."""
    names = study.global_policies()
    return {**{name: study.results("random", name) for name in names},
            "best_local": study.results("fig14_local_range", f"c{study.best_local():02d}")}


def _summary_key(name: str) -> str:
    """`summary.json`'s key of a policy's success ("nearest_neighbor_success", "nn_full_success", ...)."""
    return f"{name}_success"


def _ci(bounds: tuple[float, float]) -> str:
    return f"{100 * bounds[0]:.0f}–{100 * bounds[1]:.0f} %"


def comparisons(study: StudyPlan, sections: list[str], random: dict[str, list[dict]]) -> list[dict]:
    """`stats.COMPARISONS` of the policies in `random` (`random_results`), paired trial by trial (`stats.paired`)."""
    found = [(stats.paired(a, random[a], b, random[b]), question) for a, b, question in stats.COMPARISONS
             if a in random and b in random]
    table = fg.markdown_table(
        ["first", "second", "what it asks", "difference", "only the first succeeds", "only the second",
         "p (exact McNemar)", f"first at {stats.LEVEL:g}"],
        [[c.first, c.second, q, f"{100 * c.difference:+.0f} points", c.only_first, c.only_second, f"{c.p_value:.2g}",
          c.verdict] for c, q in found])
    atomic_write_text(study.out / "tables" / "comparisons.md", table)
    sections.append(
        "## Paired comparisons on random orientations\n\n"
        f"Every policy above played the same {study.s.trials} headings with the same initial-state seeds (the best "
        "local policy too, in figure 14), so two policies can be compared trial by trial: the trials where exactly "
        "one of them succeeds decide (an exact two-sided McNemar test). Each rate's own 95 % interval is in the "
        "table above; a paired difference can be told apart within them, and one that is not told apart at "
        f"{stats.LEVEL:g} is within the luck of these trials.\n\n" + table)
    return [c.to_dict() for c, _ in found]


def training_section(study: StudyPlan, sections: list[str]) -> None:
    reports = {n.name: json.loads(study.net_report(n.name).read_text()) for n in study.s.networks}
    fg.plot_training(reports, study.out / "figures" / "training.png")
    rows = [[name, r["n_train"], r["n_val"], len(r["val_loss"]), r["best_epoch"], f"{r['initial_val_loss']:.4g}",
             f"{r['best_val_loss']:.4g}"] for name, r in reports.items()]
    table = fg.markdown_table(["network", "train steps", "validation steps", "epochs run", "kept epoch",
                               "val MSE before", "val MSE kept"], rows)
    atomic_write_text(study.out / "tables" / "training.md", table)
    sections.append(
        "## Network training (paper section 8.4)\n\n"
        f"{study.s.nn_samples} samples of each local policy "
        + (f"from headings uniform within ±{study.half_cell:g}° of its condition (`nn_data_cell: true`, ours; "
           "`nn_data_cell: false`: from the condition's heading)" if study.s.nn_data_cell
           else "from its own initial state (`nn_data_cell: false`)")
        + f", with its exploration "
        f"noise times {study.s.nn_noise_scale:g} (`nn_noise_scale`); the networks learn from {used_episodes(reports, study.s.network_samples)}; "
        "targets: the local controllers' mean actions at the visited states"
        + (f", and at {study.s.nn_augment} perturbed copies of each (within {study.s.nn_augment_scale:g} times "
           "the spread of the local policy's samples, tube untouched; `nn_augment`, ours: the paper's plain "
           "regression is `nn_augment: 0`); " if study.s.nn_augment else " (`nn_augment: 0`: plain regression, "
           "as the paper); ") +
        f"{int(round(100 * 0.15))} % of the trajectories held out; early stopping on the validation loss. "
        + ("The networks also take the episode's control step t as their last input (`+time` selectors, "
           "`nn_time: true`, ours: `nn_time: false` gives the paper's time-invariant networks).\n\n" if study.s.nn_time
           else "The networks are time-invariant, as the paper's (`nn_time: false`).\n\n")
        + selection_text(study, reports) + ensemble_text(study, reports) + "![](figures/training.png)\n\n" + table)


def learning_episodes(study: StudyPlan) -> str:
    """Where the local policies' learning episodes start (`StudySettings.learn_cell`)."""
    if study.s.learn_cell:
        return (f"learning from episodes at headings uniform within ±{study.half_cell:g}° of the condition "
                f"with initial-state noise {study.s.init_noise:g}, `learn_cell: true`, ours; `learn_cell: false` "
                "learns at the condition's heading alone, as the paper's section 7")
    return "learning from episodes at the condition's heading alone, as the paper's section 7 (`learn_cell: false`)"


def ensemble_text(study: StudyPlan, reports: dict) -> str:
    """With `nn_ensemble` > 1: what the ensembles are and their members' validation losses."""
    k = study.s.nn_ensemble
    if k == 1:
        return ""
    parts = [f"{name}: " + " / ".join(f"{v:.3g}" for v in rep["member_best_val_loss"]) for name, rep in reports.items()]
    return (f"Each network is the mean of {k} trainings with different seeds (split, initialization, batch order "
            f"and augmentation), merged into one ReLU MLP {k} times as wide whose blocks compute the members "
            "exactly (`nn_ensemble`, ours; `nn_ensemble: 1` trains one network, as the paper). The curves and "
            "the table show the first member; the members' kept validation MSE: " + "; ".join(parts) + ".\n\n")


def selection_text(study: StudyPlan, reports: dict) -> str:
    """With `nn_seeds` > 1: each candidate's closed-loop selection success and the one kept."""
    if study.s.nn_seeds == 1:
        return ""
    parts = [f"{name}: " + " / ".join(f"{100 * r:.0f} %" for r in rep["selection_success"])
             + f" (kept seed {rep['selected']})" for name, rep in reports.items()]
    return (f"Each network trained with {study.s.nn_seeds} seeds (`nn_seeds`); kept: the most successful in "
            f"{study.s.nn_select_trials} closed-loop trials on selection headings of their own, not the evaluations' "
            "(the tables below show the kept training): " + "; ".join(parts) + ".\n\n")


def used_episodes(reports: dict, mode: str) -> str:
    """Which episodes the networks were trained on, in words, from their training reports."""
    first = next(iter(reports.values()), {})
    used, available = first.get("episodes_used"), first.get("episodes_available")
    if used is None:
        return "every episode"
    if mode == "successful" and used < available:
        return f"the {used} of {available} episodes that pick the tube up (`network_samples: successful`)"
    if mode == "successful":
        return (f"every episode ({available}: `network_samples: successful` leaves out none when all, "
                "or fewer than two, pick the tube up)")
    return f"all {available} episodes (`network_samples: all`)"


def cross_validation(study: StudyPlan, sections: list[str], local_range: list[float], globals_: dict) -> dict:
    """Figure 22's table: rows = policies, columns = named conditions + random."""
    cols = named_conditions(study.s.conditions)
    names = [label for label, _ in study.cv_rows()]
    values = np.zeros((len(names), len(cols) + 1))
    for r, label in enumerate(names):
        for c, j in enumerate(cols):
            values[r, c] = fg.rate(study.results("cross_validation", f"{label}@c{j:02d}"))
    values[:study.s.conditions, -1] = local_range
    values[study.s.conditions, -1] = globals_[NEAREST_NEIGHBOR]
    if BLIND_NETWORK in names:
        values[-1, -1] = globals_[BLIND_NETWORK]
    headers = [_label(study, j) for j in cols] + ["random"]
    fg.plot_table(names, headers, values, study.out / "figures" / "fig22_cross_validation.png",
                  "Fig. 22: cross-validation (success)")
    table = fg.markdown_table(["policy", *headers], [[n, *[fg.pct(v) for v in row]] for n, row in zip(names, values)])
    atomic_write_text(study.out / "tables" / "cross_validation.md", table)
    sections.append(
        "## Cross-validation (paper figure 22's layout)\n\n"
        f"Each policy at four named conditions ({study.s.cell_trials} trials at the condition's heading, small "
        "initial-state noise) and on the random orientations above. Paper (hardware, 4 conditions): local "
        "controllers succeed somewhat beyond their own condition, none works everywhere, the network is on par "
        "at the conditions and better on random ones.\n\n![](figures/fig22_cross_validation.png)\n\n" + table)
    return {"rows": names, "columns": headers, "success": values.tolist()}


def caveat_section(study: StudyPlan, sections: list[str], globals_: dict, best: int) -> dict:
    names = [*study.global_policies(), "best_local"]
    span = (-study.s.span_deg / 2, study.s.span_deg / 2)
    panels, rows, rates = [], [], {}
    for name in names:
        res = study.results("caveat", name)
        rates[name] = fg.rate(res)
        panels.append((name, res, study.angles))
        before = globals_.get(name) if name != "best_local" else globals_["best_local"]
        rows.append([name if name != "best_local" else f"best local (c{best:02d})", fg.pct(before),
                     fg.pct(rates[name])])
    fg.plot_map_grid(panels, study.out / "figures" / "caveat_randomized_hand.png",
                     f"Randomized initial hand pose (±{study.s.caveat_noise:.0%} of each joint's range)", span)
    table = fg.markdown_table(["policy", f"initial noise {study.s.init_noise:.0%}",
                               f"randomized hand ({study.s.caveat_noise:.0%})"], rows)
    atomic_write_text(study.out / "tables" / "caveat.md", table)
    sections.append(
        "## The paper's caveat: randomized initial hand pose\n\n"
        "The paper resets the hand to the start of the nearest condition's controller, which could cue the "
        "network. Here every condition starts from the same zero pose (paper figure 8), so the reset carries no "
        "cue by construction; the caveat study goes further and randomizes the initial hand pose: joints and "
        f"pressures uniform within ±{study.s.caveat_noise:.0%} of their ranges (the sim's "
        "`initial_state.noise_fraction`, which also shifts the tube by the same fraction of ±5 cm and ±180°; "
        "maps plot the actual initial heading). Same headings and seeds as above.\n\n"
        "![](figures/caveat_randomized_hand.png)\n\n" + table)
    return rates


def write_report(study: StudyPlan, timings: dict[str, float]) -> dict:
    """All figures and tables, report.md and summary.json; returns the summary. `timings`: the
    stages' wall time, s (``timings.json``)."""
    sections: list[str] = []
    cond = condition_figures(study, sections)
    random = random_results(study)
    global_figures(study, sections, random)
    best = study.best_local()
    globals_ = {name: fg.rate(rows) for name, rows in random.items()}
    held = {name: fg.held_rate(rows) for name, rows in random.items()}
    ci = {name: stats.rows_interval(rows) for name, rows in random.items()}
    paired = comparisons(study, sections, random)
    failures = failures_by_cell(study, sections, random)
    training_section(study, sections)
    cv = cross_validation(study, sections, cond["fig14_local_range"], globals_)
    caveat = caveat_section(study, sections, globals_, best)
    videos = rollout_videos(study, sections, random)
    summary = {
        "nearest_neighbor_success": globals_[NEAREST_NEIGHBOR],
        **{f"{n.name}_success": globals_[n.name] for n in study.s.networks},
        "best_local_success": globals_["best_local"], "best_local_condition": best,
        "lifted_any_angle_success": {_summary_key(k): v for k, v in held.items()},
        "success_interval_95": {_summary_key(k): list(v) for k, v in ci.items()},
        "paired_comparisons": paired, "random_failures_by_half_cell": failures,
        "paper": {"nearest_neighbor_success": PAPER_NEAREST, "nn_blind_touch_success": 0.74},
        "conditions_deg": study.angles,
        "demo_neighborhood_success": cond["fig12a_demo"], "local_neighborhood_success": cond["fig12b_local"],
        "start_neighborhood_success": cond["fig12c_start"],
        "local_whole_range_success": cond["fig14_local_range"],
        "cross_validation": cv, "caveat_randomized_hand_success": caveat, "rollout_videos": videos,
        "settings": study.s.identity(), "stage_wall_s": timings,
    }
    atomic_write_text(study.out / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(study.out / "report.md", _report_text(study, summary, sections))
    return summary


def _report_text(study: StudyPlan, summary: dict, sections: list[str]) -> str:
    s = study.s
    held = summary["lifted_any_angle_success"]
    ci = summary["success_interval_95"]
    rows = [["nearest neighbor, random orientations (fig. 15)", fg.pct(summary["nearest_neighbor_success"]),
             _ci(ci["nearest_neighbor_success"]), fg.pct(held["nearest_neighbor_success"]), "90.8 %", ">= 90 %"]]
    rows += [[f"{n.name}: {n.hidden_layers}x{n.width}, inputs {study.selector(n)} (fig. {n.paper_figure})",
              fg.pct(summary[f"{n.name}_success"]), _ci(ci[f"{n.name}_success"]), fg.pct(held[f"{n.name}_success"]),
              n.paper_note, ISSUE_TARGETS.get(n.name, "")] for n in s.networks]
    rows.append([f"best single local policy, c{summary['best_local_condition']:02d} (fig. 14)",
                 fg.pct(summary["best_local_success"]), _ci(ci["best_local_success"]),
                 fg.pct(held["best_local_success"]), "well below the networks", "well below nearest neighbor"])
    head = fg.markdown_table(["figure", "ours", "95 % interval", "ours, lifted and held at any angle", "paper",
                              "issue target"], rows)
    head += "\nPaired on the same trials: " + "; ".join(
        f"{c['first']} {100 * c['difference']:+.0f} points against {c['second']} (p = {c['p_value']:.2g}, "
        f"{c['verdict']})" for c in summary["paired_comparisons"]) + ".\n"
    return (f"# Generalization across tube orientations (paper section 8)\n\n"
            f"{s.conditions} conditions over {s.span_deg:g}° ({', '.join(f'{a:+.0f}°' for a in study.angles)}), "
            f"{s.iterations} iterations of N = {s.samples} per local policy (KL step {s.kl_step:g} per time step, `kl_step`), {s.trials} trials per evaluation, "
            f"seed {s.seed}. Wall time per stage, s (summed over resumed invocations): "
            f"{json.dumps(summary['stage_wall_s'])}. The paper's figures are not "
            "reproduced as images: its numbers and statements stand beside ours.\n\n" + head + "\n"
            + "\n\n".join(sections))
