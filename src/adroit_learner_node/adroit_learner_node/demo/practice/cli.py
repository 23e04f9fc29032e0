"""``adroit practice``: search a scripted-operator strategy for one tube heading.

    adroit practice --heading -45 [--budget 600] [--offsets -6 0 6] [--noise 0.01 --seeds 1]
        [--turn 0.69] [--seed S] [--method cma --popsize 16 --sigma 1] [--held] [--replay]
        [--start LIBRARY.yaml] [--out LIBRARY.yaml] [--floor RATE] [--note TEXT]
    adroit practice --heading 63 --method cell [--params turn2 ...] [--study-seed 3] [--workers 2]
    adroit practice --heading 81 --cell DIR [--start LIBRARY.yaml] [--study-seed S] [--learn]

How the strategies of the operator's library (demo/data/strategies.yaml) were found. The
default search is a (1+1) evolution strategy (``--method one-plus-one``) from the best of the
known strategies (with ``--turn``, also each of them grasping with the wrist at a limit and
turning by that much while lifting); ``--method cma`` is CMA-ES, ``--budget`` generations of
``--popsize`` candidates. A candidate is played through the teleop mapping on one in-process
MuJoCo driver (as `operator.demonstrate` plays it), at the heading plus each of ``--offsets``
and from each initial-state noise seed of ``--seeds`` (noise fraction ``--noise``), and scored
per rollout (`rehearse`): success dominates, and without it lifting and aligning the tube
still count (``--held``: the alignment only as far as the tube is held up). With ``--replay``
the offsets and seeds score the open-loop replay of the demonstration's valve commands
instead (what the generalization study evaluates as figure 12a).

With ``--method cell`` the search is a coordinate search scored by the study's cell measure
(`cell.cell_scorer`): for each parameter of ``--params`` in turn (default: all), candidates
move it by ``--steps`` times its `search.STEP`, each is scored by its teleop law's success over
the study condition's cell of ``--heading`` (``--trials`` trials on study seed ``--study-seed``,
3 by default, which no reported study uses), and the best replaces the current strategy (by
default the library's at the heading) if it succeeds more often there and on the cell trials of
study seed ``--confirm-seed`` (4; ``--no-confirm``: on the search's trials alone). Each
candidate costs ``--trials`` closed-loop trials (``--workers`` share them), so this search
refines a strategy the others found.

With ``--cell DIR`` it searches nothing: it measures a strategy (``--start``, else the library's
one the operator plays) as the generalization study would at the study condition of
``--heading`` (the demonstration, its teleop law over the cell's trials and, with ``--learn``,
the local policy learned from it), printing the success by sixth of the cell and writing
``DIR/cell.json``. That is what decides whether a strategy is kept.

The result is a strategy library entry (`demo.library`): the strategy's parameters, this
command line (`command_line`) and its success floor over the search's rollouts (``--floor``,
else the share of them it succeeds in, less one rollout when there are several). ``--out``
writes it to a library file (added, or replacing the entry at ``--heading``) at each new best,
so a stopped search keeps what it found; ``--start`` begins a search from a library file's
entry, so a search can go on in stages. Without ``--out`` the entry is printed as YAML.
Contact makes the outcome sensitive to the last digits of the parameters, so a re-run finds a
strategy of the same kind, not the same numbers.
"""

from __future__ import annotations

import argparse
import math
import shlex
from pathlib import Path

from adroit_msgs_py.geometry import heading_distance_deg
from adroit_learner_node.demo.library import Floor, LibraryEntry, dump_library, load_library, with_entry
from adroit_learner_node.demo.operator import STRATEGIES
from adroit_learner_node.demo.practice import cell, search
from adroit_learner_node.demo.practice.rehearse import Rehearsal
from adroit_learner_node.demo.strategy import Strategy
from adroit_learner_node.generalize import trials as tr
from adroit_learner_node.outputs import atomic_write_text

DEFAULT_BUDGET = {"one-plus-one": 600, "cma": 600, "cell": 1}
"""``--budget`` by method: candidates, generations, passes over the parameters."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``adroit practice``."""
    parser.description = __doc__
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--heading", type=float, required=True, metavar="DEG",
                        help="tube heading, deg: where the strategy is practiced, and its library entry's")
    parser.add_argument("--method", choices=("one-plus-one", "cma", "cell"), default="one-plus-one",
                        help="one-plus-one: (1+1) evolution search, --budget candidates; cma: CMA-ES, --budget "
                             "generations; cell: coordinate search scored over the study cell, --budget passes")
    parser.add_argument("--budget", type=int, default=None,
                        help="one-plus-one: candidates (default 600); cma: generations (600); cell: passes (1)")
    parser.add_argument("--offsets", type=float, nargs="+", default=[0.0], metavar="DEG",
                        help="deg around the heading to play the rollouts at (also the floor's)")
    parser.add_argument("--noise", type=float, default=0.0, help="initial-state noise fraction of the rollouts")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="initial-state seeds of the rollouts")
    parser.add_argument("--turn", type=float, default=None,
                        help="also start from every known strategy turning the wrist by this much (rad) "
                             "while lifting, from the WRJ1 limit opposite the turn")
    parser.add_argument("--seed", type=int, default=None, help="seed of the search (default: from the heading)")
    parser.add_argument("--replay", action="store_true",
                        help="score the open-loop replay of the demonstration at the offsets and seeds")
    parser.add_argument("--held", action="store_true",
                        help="count the alignment only as far as the tube is held up (rollout_score)")
    parser.add_argument("--popsize", type=int, default=16, help="cma: candidates per generation")
    parser.add_argument("--sigma", type=float, default=1.0, help="cma: initial step, in units of each STEP")
    parser.add_argument("--params", nargs="+", default=None, metavar="NAME",
                        help="cell: the parameters searched, in this order (default: all)")
    parser.add_argument("--steps", type=float, nargs="+", default=[-1.0, -0.5, 0.5, 1.0],
                        help="cell: each candidate's move, in units of the parameter's STEP (default %(default)s)")
    parser.add_argument("--study-seed", type=int, default=None,
                        help="--cell: the study's seed (default 0); --method cell: the seed of the cell trials "
                             "it scores on (default 3, which no reported study uses)")
    parser.add_argument("--confirm-seed", type=int, default=None,
                        help="--method cell: a candidate that beats the current strategy is kept only if it "
                             "also succeeds more often on this study seed's cell trials (default 4)")
    parser.add_argument("--no-confirm", action="store_true",
                        help="--method cell: keep the best candidate on the search's trials alone")
    parser.add_argument("--trials", type=int, default=100,
                        help="--cell, --method cell: trials in the cell, as the study's --trials (default %(default)s)")
    parser.add_argument("--workers", type=int, default=1,
                        help="--cell, --method cell: trial processes (default %(default)s)")
    parser.add_argument("--start", type=Path, default=None, metavar="FILE",
                        help="start from a strategy library file's entry at --heading (or its only entry)")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help="the strategy library file to write the entry to, at each new best (added, or "
                             "replacing the one at --heading; created if missing)")
    parser.add_argument("--floor", type=float, default=None, metavar="RATE",
                        help="the entry's success floor over the rollouts (default: the share the strategy "
                             "succeeds in, less one rollout when there are several)")
    parser.add_argument("--note", default=None, help="the entry's note: what the strategy does")
    parser.add_argument("--cell", type=Path, default=None, metavar="DIR",
                        help="search nothing: measure the strategy in the study's cell of --heading, in DIR")
    parser.add_argument("--learn", action="store_true", help="--cell: also learn and measure the local policy")


def run(args: argparse.Namespace) -> int:
    """``adroit practice``: a search (or, with ``--cell``, a measurement) at ``--heading``."""
    check(args)
    start = None if args.start is None else load_start(args.start, args.heading)
    if args.cell is not None:
        return cell.measure(args.heading, start, args.cell, 0 if args.study_seed is None else args.study_seed,
                            args.learn, args.trials, args.workers)
    if args.out is not None and args.out.exists():
        load_library(args.out)  # refuse a file that is not a library before searching
    rehearsals: list[Rehearsal] = []

    def rehearsal() -> Rehearsal:
        if not rehearsals:
            rehearsals.append(Rehearsal(args.held))
        return rehearsals[0]

    def keep(strategy: Strategy, _score: float) -> None:
        """The best so far to ``--out`` (atomically: a stopped search leaves a whole file)."""
        write_entry(args.out, entry_of(args, strategy, rehearsal()))

    kept = keep if args.out is not None else None
    budget = DEFAULT_BUDGET[args.method] if args.budget is None else args.budget
    if args.method == "cell":
        strategy = search_cell(args, start, kept, budget)
    else:
        strategy, score = search.practice_heading(
            args.heading, budget, tuple(args.offsets), args.noise, tuple(args.seeds), args.replay, args.seed,
            turn=args.turn, start=start, method=args.method, popsize=args.popsize, sigma=args.sigma,
            held=args.held, keep=kept, rehearsal=rehearsal())
        print(f"heading {args.heading:g} deg: score {score:.2f} ({'succeeds' if score > 5 else 'fails'})")
    entry = entry_of(args, strategy, rehearsal())
    if not rehearsal().successes(strategy, args.heading, Floor()):
        print(f"warning: its demonstration at {args.heading:g} deg fails")
    if args.out is not None:
        write_entry(args.out, entry)
        print(f"{args.out}: the entry at {args.heading:g} deg")
    else:
        print(dump_library([entry]).split("strategies:\n", 1)[1], end="")
    return 0


def check(args: argparse.Namespace) -> None:
    """ValueError naming the option for a value no search can take."""
    if not math.isfinite(args.heading):
        raise ValueError(f"--heading: expected a finite angle, deg, got {args.heading}")
    if args.floor is not None and not 0.0 <= args.floor <= 1.0:
        raise ValueError(f"--floor: expected a success rate in [0, 1], got {args.floor}")
    if not math.isfinite(args.noise) or args.noise < 0.0:
        raise ValueError(f"--noise: expected a noise fraction >= 0, got {args.noise}")
    if any(s < 0 for s in args.seeds):
        raise ValueError(f"--seeds: expected seeds >= 0, got {args.seeds}")
    if not all(math.isfinite(o) for o in args.offsets):
        raise ValueError(f"--offsets: expected finite angles, deg, got {args.offsets}")


def load_start(path: Path, heading_deg: float) -> Strategy:
    """``--start``: the strategy of a library file's entry at `heading_deg`, or of its only entry."""
    try:
        entries = load_library(path)
    except OSError as exc:
        raise ValueError(f"--start {path}: {exc}") from exc
    except ValueError as exc:
        raise ValueError(f"--start {path}: not a strategy library ({exc})") from exc
    if len(entries) == 1:
        return entries[0].strategy
    for e in entries:
        if heading_distance_deg(e.heading_deg, heading_deg) == 0.0:
            return e.strategy
    raise ValueError(f"--start {path}: no entry at {heading_deg:g} deg; its headings are "
                     + ", ".join(f"{e.heading_deg:g}" for e in entries))


def floor_of(args: argparse.Namespace, strategy: Strategy, rehearsal: Rehearsal) -> Floor:
    """The entry's floor: the search's rollouts (``--offsets`` x ``--seeds`` at ``--noise``, under the
    teleop) and ``--floor``, else the share of them the strategy succeeds in, less one rollout's
    margin when there are several (contact makes a rollout's outcome differ between machines)."""
    rollouts = Floor(1.0, tuple(float(o) for o in args.offsets), tuple(args.seeds), float(args.noise))
    if args.floor is not None:
        return Floor(float(args.floor), rollouts.offsets_deg, rollouts.seeds, rollouts.noise)
    successes = rehearsal.successes(strategy, args.heading, rollouts)
    least = successes if rollouts.count == 1 else max(successes - 1, 0)
    return Floor(least / rollouts.count, rollouts.offsets_deg, rollouts.seeds, rollouts.noise)


def entry_of(args: argparse.Namespace, strategy: Strategy, rehearsal: Rehearsal) -> LibraryEntry:
    """The library entry of `strategy`, found by the command of `args`."""
    return LibraryEntry(float(args.heading), strategy, command_line(args), floor_of(args, strategy, rehearsal),
                        args.note or "")


def write_entry(path: Path, entry: LibraryEntry) -> None:
    """Add `entry` to the library file at `path` (replacing one at its heading; a new file if none)."""
    entries = load_library(path) if Path(path).exists() else ()
    atomic_write_text(Path(path), dump_library(with_entry(entries, entry)))


def command_line(args: argparse.Namespace) -> str:
    """The ``adroit practice`` command of `args`: every option that differs from its default."""
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    words = ["adroit", "practice"]
    for action in parser._actions:
        if not action.option_strings or action.dest in ("help", "out"):  # where it is written changes nothing
            continue
        value = getattr(args, action.dest, action.default)
        if value == action.default:
            continue
        option = action.option_strings[0]
        if action.nargs == 0:
            words.append(option)
        elif isinstance(value, (list, tuple)):
            words += [option] + [_word(v) for v in value]
        else:
            words += [option, _word(value)]
    return shlex.join(words)


def _word(value: object) -> str:
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() else repr(value)
    return str(value)


def search_cell(args: argparse.Namespace, start: Strategy | None, keep, budget: int) -> Strategy:
    """``--method cell``: `search.coordinate_search` scored by `cell.cell_scorer`; prints each pass's
    candidates and returns the best strategy."""
    seed = 3 if args.study_seed is None else args.study_seed
    confirm_seed = None if args.no_confirm else (4 if args.confirm_seed is None else args.confirm_seed)
    if confirm_seed == seed:
        raise ValueError(f"--confirm-seed {confirm_seed}: must differ from the search's study seed {seed}")
    params = tuple(args.params) if args.params else tuple(search.STEP)
    search.check_params(params)
    with tr.TrialPool(args.workers) as pool:
        try:  # refuses a heading off the study's conditions, then bad study settings
            score = cell.cell_scorer(args.heading, seed, args.trials, pool)
            confirm = None if confirm_seed is None else cell.cell_scorer(args.heading, confirm_seed, args.trials,
                                                                         pool)
        except ValueError as exc:
            raise ValueError(f"--method cell: {exc}") from exc
        start = dict(STRATEGIES).get(args.heading) if start is None else start
        if start is None:
            raise ValueError(f"--method cell: no strategy was practiced at {args.heading:g} deg; give --start")
        strategy, value = search.coordinate_search(score, start, params, tuple(args.steps), budget,
                                                   report=lambda line: print(line, flush=True), keep=keep,
                                                   confirm=confirm)
    print(f"heading {args.heading:g} deg: {100 * value:.0f} % of the cell's {args.trials} trials (study seed {seed})")
    return strategy
