"""``sheepdog demo``: one closed-loop episode in the twin (no GUI) with its report.

The twin runs in ``arms`` mode by default (two UR3s move the tools, as on the real cell);
``--mode kinematic`` moves the tools without arms.

Writes ``DIR/report.json``, ``DIR/summary.png`` and ``DIR/episode.gif`` (observations with
overlays, and frames of the tool and arms moving), with ``--rerun`` also ``DIR/episode.rrd``;
with an LLM or a VLM also ``DIR/exchanges.jsonl`` (every model request and response;
``--replay`` re-runs the episode offline from such a file with the same decisions). Exits 0
when every particle ended in the box, 1 when not, 2 on bad arguments. API keys come from the
environment only (``SHEEPDOG_LLM_API_KEY``, ``SHEEPDOG_VLM_API_KEY`` or ``OPENAI_API_KEY``).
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
    p.add_argument("--mode", choices=("arms", "kinematic"), default="arms",
                   help="arms (default): two UR3s move the tools; kinematic: no arms")  # fmt: skip
    p.add_argument("--max-actions", type=int, default=80)
    p.add_argument("--camera", choices=("ideal", "realistic"), default="ideal",
                   help="ideal, or realistic (noise, blur, JPEG, lens, light)")  # fmt: skip
    p.add_argument("--particle-kind", choices=("candy", "pale", "dark"), default="candy",
                   help="candy, pale (on a dark table) or dark grains")  # fmt: skip
    p.add_argument("--ground-truth", action="store_true", help="plan on the true state")
    p.add_argument("--planner", choices=("rules", "llm"), default="rules")
    add_model_flags(p)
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
    args.out.mkdir(parents=True, exist_ok=True)
    task_settings = task_settings_from_args(args, default_record=args.out / "exchanges.jsonl")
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
    if row.get("model_requests"):
        models = ", ".join(
            f"{what} {row[key]}"
            for what, key in (("llm", "model"), ("vlm", "vlm_model"))
            if row[key]
        )
        print(
            f"planner {row['planner']} ({models}; prompt {row['prompt_version']}, "
            f"{row['recorder']}): {row['model_requests']} requests, {row['fallbacks']} fallbacks, "
            f"latency p50 {_fmt(row['model_latency_p50_s'])} s, "
            f"p95 {_fmt(row['model_latency_p95_s'])} s"
        )
    if args.record is None and args.replay is None and row.get("model_requests"):
        paths["exchanges"] = args.out / "exchanges.jsonl"
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0 if row["success"] else 1


def add_model_flags(p: argparse.ArgumentParser) -> None:
    """The LLM/VLM flags shared by ``demo`` and ``eval``."""
    p.add_argument(
        "--llm-url",
        default=None,
        help="OpenAI-compatible base URL (--planner llm; or SHEEPDOG_LLM_URL)",
    )
    p.add_argument("--llm-model", default=None, help="LLM model name (or SHEEPDOG_LLM_MODEL)")
    p.add_argument(
        "--vlm-url",
        default=None,
        help="OpenAI-compatible base URL of a VLM: straggler check and start choice "
        "(or SHEEPDOG_VLM_URL)",
    )
    p.add_argument("--vlm-model", default=None, help="VLM model name (or SHEEPDOG_VLM_MODEL)")
    p.add_argument(
        "--step-deadline",
        type=float,
        default=None,
        metavar="S",
        help="budget of all model calls of one step, seconds (default 12)",
    )
    p.add_argument("--record", type=Path, default=None, metavar="FILE", help="JSONL of exchanges")
    p.add_argument(
        "--replay",
        type=Path,
        default=None,
        metavar="FILE",
        help="re-run offline from a recorded JSONL (no model contacted)",
    )


def model_options(args: argparse.Namespace) -> dict[str, object]:
    """The task-planner options the model flags set (``planner.tasks.options``)."""
    pairs = (
        ("llm_url", args.llm_url),
        ("llm_model", args.llm_model),
        ("vlm_url", args.vlm_url),
        ("vlm_model", args.vlm_model),
        ("step_deadline_s", args.step_deadline),
        ("record", None if args.record is None else str(args.record)),
        ("replay", None if args.replay is None else str(args.replay)),
    )
    return {k: v for k, v in pairs if v is not None}


def task_settings_from_args(args: argparse.Namespace, default_record: Path | None) -> object:
    """Task planner settings from the flags and the environment; with an LLM or a VLM and
    neither ``--record`` nor ``--replay``, the exchanges go to ``default_record``."""
    import os

    from planner.errors import PlannerError
    from planner.tasks.options import task_settings_from

    options = model_options(args)
    if args.replay is not None and not args.replay.is_file():
        raise CommandError(f"--replay: no such file {args.replay}")
    try:
        settings = task_settings_from(args.planner, options, os.environ)
        uses_model = settings.llm is not None or settings.vlm is not None
        if uses_model and "record" not in options and "replay" not in options and default_record:
            options["record"] = str(default_record)
            settings = task_settings_from(args.planner, options, os.environ)
        if "record" in options and default_record is not None:  # one episode: a fresh file
            Path(str(options["record"])).unlink(missing_ok=True)
    except PlannerError as exc:
        raise CommandError(str(exc)) from None
    return settings


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f}"
