"""`sheepdog robot --config FILE [--live] [--cycles N] [--report FILE]`: the cell runs the one
loop (``planner.loop``, the code ``sheepdog demo`` runs) with the UR3s as its executor.

Dry run against the twin unless ``--live``: the twin (its ``[twin]`` section sets seed,
particles, layout and mode) executes exactly the TCP poses and times RTDE would get. The run is
the full task: grasp, herd, push, check, release. ``--report`` writes the demo's report.json
fields (``action_trace`` included) plus the executor's ``live``/``stopped``/``finished``.
A fault (no camera frame, an arm fault, an overrun) latches the stop, which stops both
arms; the loop ends and the report is still written, ``stopped`` naming the fault.
Exit codes: 0 the run ended normally (the task done, or the cycle budget spent), 1 a fault
stopped the cell (or it was already stopped), 2 a bad config or bad arguments (the message
names the bad key).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from sheepdog.commands import CommandError


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {n}")
    return n


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robot",
        help="robot-side executor (dry run against the twin unless --live)",
        description="Observe -> plan -> execute cycles on the cell described by --config.",
    )
    p.add_argument(
        "--config", required=True, help="cell config TOML (see clients/cell.example.toml)"
    )
    p.add_argument("--live", action="store_true", help="drive the real arms over RTDE")
    p.add_argument("--cycles", type=_positive_int, help="stop after N actions (default 80)")
    p.add_argument("--strategy", default="herd", help="herding strategy (default herd)")
    p.add_argument("--report", type=Path, help="write the run report as JSON to this file")
    p.add_argument("--check", action="store_true", help="only validate the config")
    p.add_argument(
        "--reset-stop",
        metavar="OPERATOR",
        help="clear a latched stop (needs --confirm-cell-clear); does not move anything",
    )
    p.add_argument(
        "--confirm-cell-clear",
        action="store_true",
        help="the operator confirms the cell is inspected and clear",
    )
    p.add_argument(
        "--planner", choices=("rules", "llm"), default=None, help="[task_planner] planner"
    )
    for flag, what in (
        ("--llm-url", "LLM base URL"),
        ("--llm-model", "LLM model"),
        ("--vlm-url", "VLM base URL (straggler check, start choice)"),
        ("--vlm-model", "VLM model"),
    ):
        p.add_argument(flag, default=None, help=f"{what} (overrides [task_planner])")
    p.set_defaults(run=run)


def task_settings(args: argparse.Namespace, cfg: Any) -> Any:
    """The task planner settings: ``[task_planner]`` keys, overridden by the flags; keys from
    the environment only.

    Raises:
        CommandError: a bad URL, model or combination (exit 2).
    """
    from planner.errors import PlannerError
    from planner.tasks.options import task_settings_from

    tp = cfg.task_planner
    options = tp.options()
    for name in ("llm_url", "llm_model", "vlm_url", "vlm_model"):
        value = getattr(args, name, None)
        if value:
            options[name] = value
    planner = getattr(args, "planner", None) or tp.planner
    try:
        return task_settings_from(planner, options, dict(os.environ))
    except PlannerError as exc:
        raise CommandError(f"bad task planner settings: {exc}") from None


def _backend(cfg: Any, live: bool, guard: Any, latch: Any) -> Any:
    if live:
        from clients.ur_rtde_backend import UrRtdeBackend

        return UrRtdeBackend(cfg, guard, latch)
    from clients.twin_backend import TwinBackend

    return TwinBackend(cfg, guard, latch)


def run(args: argparse.Namespace) -> int:
    from clients.camera import open_camera
    from clients.config import load_config
    from clients.errors import ClientError, ConfigError
    from clients.safety import SafetyGuard, StopLatch

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        raise CommandError(f"bad config {args.config}: {exc}") from None
    if args.live and cfg.camera.source == "twin":
        raise CommandError(
            f"bad config {args.config}: camera.source: 'twin' cannot drive real arms (--live)"
        )
    tasks = task_settings(args, cfg)
    if args.check:
        models = "".join(
            f", {name} {m.model}" for name, m in (("llm", tasks.llm), ("vlm", tasks.vlm)) if m
        )
        print(f"{args.config}: ok ({', '.join(cfg.arms)} arms, camera {cfg.camera.source}{models})")
        return 0
    latch = StopLatch(path=cfg.safety.latch_file or None)
    guard = SafetyGuard(cfg)
    if args.reset_stop is not None:
        return _reset(args, cfg, guard, latch)
    if latch.tripped:
        print(
            f"the cell is stopped: {latch.record.reason if latch.record else ''}", file=sys.stderr
        )
        print(
            "inspect it, then: sheepdog robot --config FILE --reset-stop NAME --confirm-cell-clear",
            file=sys.stderr,
        )
        return 1
    mode = "LIVE: moving the real arms" if args.live else "dry run against the twin"
    print(f"sheepdog robot: {mode}", file=sys.stderr)
    if args.live and not cfg.safety.latch_file:
        print(
            "warning: [safety] latch_file is not set: a stop will not survive a restart",
            file=sys.stderr,
        )
    try:
        with _backend(cfg, args.live, guard, latch) as backend:
            camera = open_camera(cfg.camera, getattr(backend, "cell", None))
            try:
                row = _run_loop(cfg, backend, camera, guard, latch, args, tasks)
            finally:
                camera.close()
    except ClientError as exc:
        latch.trip(f"{type(exc).__name__}: {exc}")
        print(f"stopped: {exc}", file=sys.stderr)
        return 1
    for i, a in enumerate(row["action_trace"]):
        arm = f" by the {a['arm']} arm" if a["arm"] else ""
        print(f"action {i}: {a['action']}{arm}, {a['delivered']} delivered")
    if args.report is not None:
        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(json.dumps(row, indent=2))
    if row["stopped"]:
        print(f"STOPPED: {row['stopped']}", file=sys.stderr)
        return 1
    print(
        f"finished: {row['finished']}; {row['particles_in_box']}/{row['particles_total']} "
        "particles in the box"
    )
    return 0


def _run_loop(
    cfg: Any,
    backend: Any,
    camera: Any,
    guard: Any,
    latch: Any,
    args: argparse.Namespace,
    tasks: Any = None,
) -> dict[str, Any]:
    """Run the one loop with the cell as executor; the report row (demo fields plus
    ``live``/``stopped``/``finished``)."""
    import time

    from clients.robot_executor import RobotExecutor
    from twin.cell import CellConfig as TwinCellConfig
    from twin.episode import EpisodeConfig, report_row
    from twin.rollout import EpisodeRunner

    t = cfg.twin
    config = EpisodeConfig(
        seed=t.seed,
        strategy=args.strategy,
        particles=t.particles,
        layout=t.layout,
        mode=t.mode,
        max_actions=args.cycles or 80,
        max_sim_time_s=float("inf") if args.live else 900.0,
        planner="llm" if tasks is not None and tasks.llm is not None else "rules",
        task_settings=tasks,
    )
    t0 = time.perf_counter()
    runner = EpisodeRunner(config, TwinCellConfig(workspace=cfg.workspace))
    executor = RobotExecutor(cfg, backend, camera, guard, latch, runner.stroke_settings_for())
    session = runner.session(None)  # the check takes each frame's homography
    with executor.watching():
        result = runner.loop(executor, session).run()
    if result.stop_reason.startswith("refused"):  # the cell kept refusing: stop, not done
        latch.trip(result.stop_reason)
    last = result.last
    total = last.particles_total if last.particles_total is not None else last.on_table or 0
    row = report_row(
        config,
        result.observations,
        result.actions,
        particles_total=int(total),
        particles_in_box=int(last.in_box or 0),
        sim_time_s=float(last.time_s),
        wall_time_s=time.perf_counter() - t0,
        layout=t.layout,
        stop_reason=result.stop_reason,
    )
    row["success"] = bool(row["success"] and total > 0)  # nothing seen is no success
    rec = latch.record
    row.update(session.report())
    row.update(
        live=bool(backend.live),
        stopped=rec.reason if rec else None,
        finished=None if rec else result.stop_reason,
    )
    return row


def _reset(args: argparse.Namespace, cfg: Any, guard: Any, latch: Any) -> int:
    from clients.errors import ClientError, StoppedLatched
    from clients.safety import StopLatch

    arms_clear = True
    if args.live:
        probe = StopLatch()  # a failed probe must not touch the real latch's file
        backend = _backend(cfg, True, guard, probe)
        try:
            backend.connect()
            arms_clear = all(backend.status(a).ok for a in cfg.arms)
        except ClientError as exc:
            print(f"cannot check the arms: {exc}", file=sys.stderr)
            arms_clear = False
        finally:
            backend.close()
    try:
        latch.reset(args.reset_stop, acknowledge=args.confirm_cell_clear, arms_clear=arms_clear)
    except StoppedLatched as exc:
        print(f"not reset: {exc}", file=sys.stderr)
        return 1
    print(f"stop cleared by {args.reset_stop}")
    return 0
