"""``sheepdog demo``: one closed-loop episode in the twin (no GUI) with its report.

Writes ``DIR/report.json``, ``DIR/summary.png`` and ``DIR/episode.gif`` (observations with
overlays, and frames of the tool and arms moving), with ``--rerun`` also ``DIR/episode.rrd``;
exits 0 when every particle ended in the box, 1 when not, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sheepdog.commands import CommandError


def _particles(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--particles must be an integer, got {text!r}") from None
    from planner.workspace import PARTICLE_RANGE

    lo, hi = PARTICLE_RANGE
    if not lo <= n <= hi:
        raise argparse.ArgumentTypeError(f"--particles must be {lo}..{hi}, got {n}")
    return n


def register(sub: argparse._SubParsersAction) -> None:
    from planner.strategies import STRATEGY_NAMES

    p = sub.add_parser("demo", help="one closed-loop herding episode in the twin, with a report")
    p.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    p.add_argument("--particles", type=_particles, default=140, help="particle count (default 140)")
    p.add_argument("--strategy", choices=STRATEGY_NAMES, default="herd")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    p.add_argument("--layout", default=None, help="scenario layout (default: from the seed)")
    p.add_argument("--mode", choices=("kinematic", "arms"), default="kinematic")
    p.add_argument("--max-actions", type=int, default=80)
    p.add_argument("--camera", choices=("ideal", "realistic"), default="ideal",
                   help="ideal, or realistic (noise, blur, JPEG, lens, light)")  # fmt: skip
    p.add_argument("--particle-kind", choices=("candy", "pale", "dark"), default="candy",
                   help="candy, pale (on a dark table) or dark grains")  # fmt: skip
    p.add_argument("--ground-truth", action="store_true", help="plan on the true state")
    p.add_argument("--planner", choices=("rules", "llm"), default="rules")
    p.add_argument("--llm-url", default=None, help="OpenAI-compatible base URL (--planner llm)")
    p.add_argument("--llm-model", default=None)
    p.add_argument("--no-video", action="store_true", help="skip the GIF")
    p.add_argument(
        "--rerun",
        action="store_true",
        help="also write DIR/episode.rrd, a Rerun episode log (needs 'sheepdog[rerun]')",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from twin.episode import EpisodeConfig
    from twin.report import write_report
    from twin.rollout import EpisodeRunner
    from twin.scenarios import LAYOUTS

    if args.layout is not None and args.layout not in LAYOUTS:
        raise CommandError(f"--layout must be one of {', '.join(LAYOUTS)}, got {args.layout!r}")
    if args.max_actions < 1:
        raise CommandError(f"--max-actions must be >= 1, got {args.max_actions}")
    if args.rerun:
        import importlib.util

        if importlib.util.find_spec("rerun") is None:
            raise CommandError("--rerun needs rerun-sdk: pip install 'sheepdog[rerun]'")
    task_settings = None
    if args.planner == "llm":
        task_settings = _llm_settings(args)
    config = EpisodeConfig(
        seed=args.seed,
        strategy=args.strategy,
        particles=args.particles,
        layout=args.layout,
        mode=args.mode,
        max_actions=args.max_actions,
        ground_truth=args.ground_truth,
        planner=args.planner,
        record_frames=not args.no_video,
        task_settings=task_settings,
        camera=args.camera,
        particle_kind=args.particle_kind,
    )
    runner = EpisodeRunner(config)
    with tqdm(total=args.particles, desc="particles in box", unit="p", file=sys.stderr) as bar:

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.n = done
            bar.refresh()

        result = runner.run(progress=progress)
    paths = write_report(result, args.out)
    if args.rerun:
        from twin.rerun_log import write_rrd

        paths["rerun"] = write_rrd(result, args.out / "episode.rrd")
    row = result.row
    print(
        f"{row['particles_in_box']}/{row['particles_total']} particles in the box after "
        f"{row['actions']} actions, {row['sim_time_s']:.1f} s sim, "
        f"{row['wall_time_s']:.1f} s wall; "
        f"cohesiveness mean {_fmt(row['cohesion']['mean'])}, clusters max {row['clusters_max']}"
    )
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0 if row["success"] else 1


def _llm_settings(args: argparse.Namespace) -> object:
    """Task planner settings for ``--planner llm`` (the API key from the environment:
    ``SHEEPDOG_LLM_API_KEY`` or ``OPENAI_API_KEY``, never the command line)."""
    import os

    from planner.errors import PlannerError
    from planner.tasks.chat import LLMSettings
    from planner.tasks.factory import TaskPlannerSettings

    if not args.llm_url and "SHEEPDOG_LLM_URL" not in os.environ:
        raise CommandError("--planner llm needs --llm-url (or SHEEPDOG_LLM_URL)")
    try:
        llm = LLMSettings.from_environ(os.environ, base_url=args.llm_url, model=args.llm_model)
    except PlannerError as exc:
        raise CommandError(str(exc)) from None
    return TaskPlannerSettings(llm=llm)


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f}"
