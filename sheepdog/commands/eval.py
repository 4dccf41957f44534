"""`sheepdog eval`: batch evaluation of seeds x strategies (see the spec and ``twin.batch``).

Writes ``--out`` (JSON ``{"episodes", "aggregates", ...}``) plus the Markdown table and the CSV
with the same stem, and one sweep plot per parameter given with several values (``--param``).
The jobs live in a SQLite store next to the output (``--store``); ``--job-id`` names the job,
so running the same command again after an interruption resumes it instead of starting over.
Exit 0 when every rollout finished, 1 when some failed (or the job was cancelled), 2 on bad
arguments. Rollouts run in ``arms`` mode (two UR3s move the tools) unless ``--param
mode=kinematic`` (or ``mode=arms,kinematic``, both) says otherwise. The exit code is the
rollouts': a sweep plot that cannot be drawn is reported on stderr and in the closing line,
never a crash after the results are written.

``--planner llm`` / ``--llm-url`` / ``--vlm-url`` ... (or the same names as ``--param``) reach
every rollout as parameters; with a model, every exchange is appended to ``--record`` (default
FILE with suffix ``.exchanges.jsonl``) and ``--replay FILE`` re-runs the rollouts offline.
API keys come from the environment of the workers only.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from planner.strategies import STRATEGY_NAMES as STRATEGIES  # the spec's names
from sheepdog.commands import CommandError, particle_range, positive_int, seed_range
from sheepdog.commands.demo import add_model_flags, model_options

log = logging.getLogger(__name__)


def _param(text: str) -> tuple[str, list]:
    name, sep, values = text.partition("=")
    if not sep or not name or not values:
        raise argparse.ArgumentTypeError(f"--param must look like NAME=V1,V2,..., got {text!r}")
    out = []
    for v in values.split(","):
        try:
            out.append(json.loads(v))
        except json.JSONDecodeError:
            out.append(v)
    return name, out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="batch evaluation of seeds x strategies in parallel workers")
    p.add_argument("--seeds", type=seed_range, required=True, metavar="A:B", help="seeds A..B-1")
    p.add_argument(
        "--particles",
        type=particle_range,
        default=(74, 140),
        metavar="MIN:MAX",
        help="particle counts drawn per seed from MIN..MAX (default 74:140)",
    )
    p.add_argument(
        "--strategy",
        action="append",
        choices=STRATEGIES,
        dest="strategies",
        metavar="NAME",
        help=f"strategy (repeatable; default herd): {STRATEGIES}",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        metavar="K",
        help="local worker processes (default: one per core)",
    )
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="HOST:PORT",
        help="Ray cluster to use with --backend ray (default: RAY_ADDRESS or local)",
    )
    p.add_argument("--out", type=Path, default=Path("out/eval.json"), metavar="FILE")
    p.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="NAME=V1,V2",
        help="sweep a rollout parameter over values (repeatable; makes a grid), e.g. "
        "mode=arms,kinematic (default mode: arms)",
    )
    p.add_argument(
        "--store",
        type=Path,
        default=None,
        metavar="FILE",
        help="SQLite job store (default: FILE with suffix .sqlite)",
    )
    p.add_argument("--job-id", default=None, help="name the job; the same id resumes it")
    p.add_argument(
        "--task",
        default="twin.rollout:run_episode",
        metavar="MODULE:FUNCTION",
        help="rollout function (default twin.rollout:run_episode)",
    )
    p.add_argument("--lease-s", type=float, default=60.0, help="task lease in seconds")
    p.add_argument("--planner", choices=("rules", "llm"), default=None, help="task planner")
    add_model_flags(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from twin.batch import BatchError, EvaluationEngine, JobSpec
    from twin.batch.export import markdown_table, write_all
    from twin.batch.plots import plot_sweeps

    strategies = tuple(args.strategies or ["herd"])
    params = dict(args.param)
    if len(params) != len(args.param):
        raise CommandError("each --param NAME may be given once")
    params.update(_model_params(args, params))
    store = args.store or args.out.with_suffix(".sqlite")
    try:
        spec = JobSpec(
            seeds=args.seeds,
            strategies=strategies,
            particles=args.particles,
            params=params,
            job_id=args.job_id,
            task=args.task,
        )
        with EvaluationEngine(
            store,
            backend=args.backend,
            workers=args.workers,
            lease_s=args.lease_s,
            ray_address=args.ray_address,
        ) as engine:
            info = engine.submit(spec)
            print(
                f"sheepdog eval: job {info.id} ({spec.total} rollouts) in {store}; "
                f"if interrupted, the same command with --job-id {info.id} resumes it",
                file=sys.stderr,
            )
            status = engine.run(info.id, progress=_progress_bar(spec.total, args.no_progress))
    except BatchError as exc:
        raise CommandError(str(exc)) from exc
    results = dict(
        status.results or {},
        job={"id": status.id, "status": status.status, "spec": spec.to_dict(), "store": str(store)},
    )
    paths = write_all(results, args.out)
    plot_note = ""
    try:
        plots = plot_sweeps(results["episodes"], args.out.parent, stem=args.out.stem)
    except Exception as exc:  # the results are written: a plot never fails the evaluation
        log.warning("sweep plots failed", exc_info=True)
        print(f"sheepdog eval: warning: sweep plots not written: {exc!r}", file=sys.stderr)
        plots, plot_note = [], f"; sweep plots failed ({type(exc).__name__})"
    print(markdown_table(results["aggregates"]), end="")
    written = [*paths.values(), *plots]
    print(
        f"job {status.id}: {status.status}, {status.done}/{status.total} done, "
        f"{status.failed} failed; wrote {', '.join(str(p) for p in written)}{plot_note}"
    )
    return 0 if status.status == "completed" else 1


def _model_params(args: argparse.Namespace, params: dict[str, list]) -> dict[str, list]:
    """The model flags as single-valued params, validated here (exit 2, not failed rollouts);
    with a model and no record/replay file, ``record`` is FILE.exchanges.jsonl."""
    import os

    from planner.errors import PlannerError
    from planner.tasks.options import split_task_options, task_settings_from

    extra: dict[str, list] = {k: [v] for k, v in model_options(args).items()}
    if args.planner is not None:
        extra["planner"] = [args.planner]
    clash = sorted(set(extra) & set(params))
    if clash:
        raise CommandError(f"{clash[0]} is given both as a flag and as --param")
    merged = {**params, **extra}
    if args.replay is not None and not args.replay.is_file():
        raise CommandError(f"--replay: no such file {args.replay}")
    for planner in merged.get("planner", ["rules"]):
        task, _ = split_task_options({k: v[0] for k, v in merged.items() if len(v) == 1})
        try:
            settings = task_settings_from(str(planner), task, os.environ)
        except PlannerError as exc:
            raise CommandError(str(exc)) from None
        uses_model = settings.llm is not None or settings.vlm is not None
        if uses_model and "record" not in merged and "replay" not in merged:
            extra["record"] = [str(args.out.with_suffix(".exchanges.jsonl"))]
            merged["record"] = extra["record"]
    return extra


def _progress_bar(total: int, disabled: bool):
    from tqdm import tqdm

    bar = tqdm(total=total, unit="rollout", file=sys.stderr, disable=disabled, dynamic_ncols=True)

    def update(st) -> None:
        bar.update(st.done + st.failed - bar.n)
        bar.set_postfix(failed=st.failed, running=st.running, refresh=False)
        if st.results is not None:
            bar.close()

    return update
