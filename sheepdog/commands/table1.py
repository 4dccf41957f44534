"""`sheepdog table1`: the paper's Table I regenerated in the twin (see ``twin.table1``).

Runs seeds x strategies x modes (``arms`` by default; ``--mode`` repeats, e.g. ``--mode arms
--mode kinematic`` for the tools without arms as columns of their own) through the batch
engine (``--in-process`` runs them here, one after another, for tiny runs), then the ``herd``
sweep of harmonics N and farthest points k, and writes ``table1.md``, ``table1.csv``,
``outcomes.csv``, the cohesion-evolution figures, ``sweep.png`` and ``episodes.json`` into
``--out``. Exit 0 when every rollout produced a row, 1 when some are missing, 2 on bad
arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from planner.strategies import STRATEGY_NAMES as STRATEGIES  # the spec's names
from sheepdog.commands import CommandError, particle_range, positive_int, seed_range

TEST_SEEDS = (1000, 1050)  # twin.table1.TEST_SEEDS (not imported: keeps the CLI start light)
MODES = ("arms", "kinematic")  # twin.cell.MODES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("table1", help="regenerate the paper's Table I (all strategies, sweep)")
    p.add_argument("--seeds", type=seed_range, default=TEST_SEEDS, metavar="A:B",
                   help="default 1000:1050, the test seeds (development seeds: 0:50)")  # fmt: skip
    p.add_argument("--particles", type=particle_range, default=(74, 140), metavar="MIN:MAX")
    p.add_argument("--strategy", action="append", choices=STRATEGIES, dest="strategies",
                   metavar="NAME", help=f"repeatable; default all of {STRATEGIES}")  # fmt: skip
    p.add_argument("--mode", action="append", choices=MODES, dest="modes",
                   help="repeatable; default arms (two UR3s); --mode arms --mode kinematic "
                   "adds the kinematic columns, e.g. 'herd (kinematic)'")  # fmt: skip
    p.add_argument("--sweep-seeds", type=seed_range, default=None, metavar="A:B",
                   help="seeds of the herd sweep (default: the first 10 of --seeds)")  # fmt: skip
    p.add_argument("--no-sweep", action="store_true", help="skip the N / k sweep")
    p.add_argument("--max-actions", type=positive_int, default=None, help="action budget")
    p.add_argument("--ground-truth", action="store_true", help="plan on the true state")
    p.add_argument("--camera", choices=("ideal", "realistic"), default="ideal",
                   help="camera preset (recorded in each episode row)")  # fmt: skip
    p.add_argument("--workers", type=positive_int, default=None, metavar="K")
    p.add_argument("--in-process", action="store_true", help="no worker processes")
    p.add_argument("--task", default="twin.rollout:run_episode", metavar="MODULE:FUNCTION")
    p.add_argument("--out", type=Path, default=Path("out/table1"), metavar="DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def _progress(enabled: bool, label: str):  # type: ignore[no-untyped-def]
    if not enabled:
        return None
    from tqdm import tqdm

    bar = tqdm(desc=label, unit="episode", file=sys.stderr)

    def update(status) -> None:  # type: ignore[no-untyped-def]
        bar.total = status.total
        bar.n = status.done + status.failed
        bar.refresh()

    return update


def run(args: argparse.Namespace) -> int:
    from twin.batch import BatchError
    from twin.table1 import SWEEPS, generate, run_rows

    strategies = tuple(args.strategies or STRATEGIES)
    modes = list(dict.fromkeys(args.modes or ["arms"]))
    fixed: dict[str, list] = {"mode": modes}
    if args.max_actions is not None:
        fixed["max_actions"] = [args.max_actions]
    if args.ground_truth:
        fixed["ground_truth"] = [True]
    if args.camera != "ideal":
        fixed["camera"] = [args.camera]
    out: Path = args.out
    store = None if args.in_process else out / "table1.sqlite"
    a, b = args.seeds
    sweep_seeds = args.sweep_seeds or (a, min(b, a + 10))
    expected = (b - a) * len(strategies) * len(modes)
    try:
        rows = run_rows(args.seeds, strategies, args.particles, fixed, store=store,
                        workers=args.workers, task=args.task,
                        progress=_progress(not args.no_progress, "table1"))  # fmt: skip
        sweep_rows: list = []
        if not args.no_sweep:
            for key, values in SWEEPS.items():
                sweep_rows += run_rows(sweep_seeds, ("herd",), args.particles,
                                       {**fixed, "mode": modes[:1], key: list(values)},
                                       store=store,
                                       workers=args.workers, task=args.task,
                                       progress=_progress(not args.no_progress, key))  # fmt: skip
                expected += (sweep_seeds[1] - sweep_seeds[0]) * len(values)
    except BatchError as exc:
        raise CommandError(str(exc)) from exc
    paths = generate(rows, sweep_rows, out)
    print((out / "table1.md").read_text())
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0 if len(rows) + len(sweep_rows) == expected else 1
