"""One arm against two arms (and two with the fence) on the same seeds, arms mode (issue 16).

Usage:
    python benchmarks/bench_dual.py --seeds 0:10 [--configs left,two,fence] [--workers 1]
        [--out /tmp/bench_dual]
    python benchmarks/bench_dual.py --from left=/tmp/l.json --from two=/tmp/t.csv ...

Configurations (``sheepdog eval --strategy herd --param mode=arms`` plus):
- ``left`` / ``right``: ``arms.only=left`` / ``arms.only=right`` (one arm; the other stays
  parked out of the camera's view);
- ``two``: both arms, one stroke at a time (today's default);
- ``fence``: both arms with ``arms.fence=true`` (the idle arm's tool as a static fence at an
  open edge while the other herds near it; ``planner.fence``).

Each configuration runs as one ``sheepdog eval`` job (``--seeds``, ``--workers``, the
particle counts eval draws per seed) under ``nice``, or is read from a recorded eval output
(``--from NAME=PATH``, its ``.json`` or ``.csv``; a NAME given again adds its seeds).
Printed: per seed and configuration, success (every candy in the box), delivered / lost,
actions, sim time, herding cohesiveness (the report's ``cohesion.mean``), clusters (the
report's ``clusters_max``, Table I's "clusters (max)"), fences and wall; then medians per
configuration (success and lost as totals) and the ratios of the medians against the
one-arm baseline (``left``, else the first configuration), paired on the seeds every
configuration has; and the medians over the seeds every configuration succeeded on.

Measured (development seeds, arms mode, 1 worker, load 6-9 on 2 cores; see the branch
report for the commands), seeds 0..19 paired, configurations left / two / fence:
success 14/20, 18/20, 19/20; candies lost 1, 1, 0 in total; median delivered 96, 110, 110;
median actions 24, 30, 29; sim 150.2, 183.6, 183.6 s; herding cohesiveness 0.698, 0.703,
0.707; clusters (max) 3, 3, 3; wall 37.2, 34.9, 40.3 s; 8 fenced strokes in all (seeds 4, 9,
11). The six one-arm failures end on refusals: the far side is out of the left arm's reach
(seed 1) or its links would hit the parked right arm (seeds 4, 9, 11, 19), plus one lost
candy (16). On the 13 seeds all three succeed: actions 25 / 28 / 28, sim 165.8 / 176.6 /
176.6 s (two arms pay for the hand-over's grasp), cohesiveness 0.700 / 0.702 / 0.702. A
fenced herd takes 17.2 s sim (median of 8) against 9.1 s unfenced (lowering and parking the
fence, parking the herding tool first).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

CONFIGS: dict[str, tuple[str, ...]] = {
    "left": ("arms.only=left",),
    "right": ("arms.only=right",),
    "two": (),
    "fence": ("arms.fence=true",),
}
"""Configuration name -> its ``--param`` values beyond ``mode=arms``."""

METRICS: tuple[tuple[str, str, str], ...] = (
    ("success", "success", "{:d}"),
    ("delivered", "particles_in_box", "{:.0f}"),
    ("lost", "particles_lost", "{:.0f}"),
    ("actions", "actions", "{:.0f}"),
    ("sim_s", "sim_time_s", "{:.1f}"),
    ("cohesive", "cohesion.mean", "{:.3f}"),
    ("clusters", "clusters_max", "{:.1f}"),
    ("fences", "fences", "{:.0f}"),
    ("wall_s", "wall_time_s", "{:.1f}"),
)
"""(printed name, report field (flattened), format)."""


def _value(row: Mapping[str, Any], field: str) -> float | None:
    """A row's numeric field (flattened name, e.g. ``cohesion.mean``), None when absent."""
    v: Any = row
    for part in field.split("."):
        if isinstance(v, Mapping) and part in v:
            v = v[part]
        elif isinstance(row, Mapping) and field in row:
            v = row[field]
            break
        else:
            return None
    if v in (None, ""):
        return None
    if isinstance(v, str):
        if v.lower() in ("true", "false"):
            return float(v.lower() == "true")
        try:
            return float(v)
        except ValueError:
            return None
    return float(v)


def _fences(row: Mapping[str, Any]) -> float | None:
    """Fenced strokes of a row: its ``fences`` field, else counted in its action trace."""
    v = _value(row, "fences")
    if v is not None:
        return v
    trace = row.get("action_trace")
    if isinstance(trace, list):
        return float(sum(1 for a in trace if isinstance(a, Mapping) and a.get("fence")))
    return None


def read_rows(path: str | Path) -> dict[int, dict[str, Any]]:
    """Episode rows by seed from an eval output (``.json``: its ``episodes``; ``.csv``)."""
    p = Path(path)
    if not p.exists():
        raise SystemExit(f"bench_dual: no such file {p}")
    if p.suffix == ".json":
        rows = json.loads(p.read_text())["episodes"]
    else:
        with p.open(newline="") as f:
            rows = list(csv.DictReader(f))
    out: dict[int, dict[str, Any]] = {}
    for r in rows:
        out[int(float(r["seed"]))] = dict(r, fences=_fences(r))
    return out


def run_config(name: str, seeds: str, workers: int, out: Path) -> Path:
    """Run one configuration as a ``sheepdog eval`` job; the path of its JSON."""
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{name}.json"
    cmd = ["nice", "-n", "10", sys.executable, "-m", "sheepdog", "eval", "--seeds", seeds,
           "--strategy", "herd", "--param", "mode=arms", "--workers", str(workers),
           "--out", str(target), "--no-progress"]  # fmt: skip
    for p in CONFIGS[name]:
        cmd += ["--param", p]
    print(f"# {name}: {' '.join(cmd[3:])}", flush=True)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return target


def _median(values: Sequence[float | None]) -> float | None:
    vs = [v for v in values if v is not None]
    return statistics.median(vs) if vs else None


def _fmt(v: float | None, fmt: str) -> str:
    if v is None:
        return "-"
    return fmt.format(int(v)) if fmt == "{:d}" else fmt.format(v)


def report(results: Mapping[str, Mapping[int, Mapping[str, Any]]]) -> str:
    """The per-seed table, the medians and the ratios against the baseline (text)."""
    names = list(results)
    seeds = sorted(set.intersection(*(set(r) for r in results.values())))
    if not seeds:
        raise SystemExit("bench_dual: the configurations share no seed")
    base = "left" if "left" in results else names[0]
    lines = [f"paired seeds: {seeds[0]}..{seeds[-1]} ({len(seeds)}); baseline: {base}", ""]
    head = ["seed", "config", *(m for m, _, _ in METRICS), "stop"]
    lines.append(" | ".join(head))
    for s in seeds:
        for n in names:
            row = results[n][s]
            vals = [_fmt(_value(row, f) if m != "fences" else row.get("fences"), fmt)
                    for m, f, fmt in METRICS]  # fmt: skip
            lines.append(" | ".join([str(s), n, *vals, str(row.get("stop_reason", ""))[:40]]))
    lines += ["", "medians (success: episodes with every candy in the box; lost: total)"]
    lines.append(" | ".join(["config", *(m for m, _, _ in METRICS)]))
    med: dict[str, dict[str, float | None]] = {}
    for n in names:
        rows = [results[n][s] for s in seeds]
        med[n] = {}
        cells = []
        for m, f, fmt in METRICS:
            vals = [_value(r, f) if m != "fences" else r.get("fences") for r in rows]
            if m in ("success", "lost", "fences"):
                v = float(sum(x for x in vals if x is not None))
                cells.append(f"{v:.0f}/{len(rows)}" if m == "success" else f"{v:.0f}")
            else:
                v = _median(vals)
                cells.append(_fmt(v, fmt))
            med[n][m] = v
        lines.append(" | ".join([n, *cells]))
    won = [s for s in seeds if all(_value(results[n][s], "success") == 1 for n in names)]
    lines += ["", f"medians over the {len(won)} seeds every configuration succeeded on"]
    for n in names:
        cells = []
        for m, f, fmt in METRICS[3:]:
            vals = [_value(results[n][s], f) if m != "fences" else results[n][s].get("fences")
                    for s in won]  # fmt: skip
            cells.append(f"{m} {_fmt(_median(vals), fmt)}")
        lines.append(f"{n}: " + ", ".join(cells))
    lines += ["", f"ratios of the medians against {base} (delivered, actions, sim, cohesive, wall)"]
    for n in names:
        if n == base:
            continue
        parts = []
        for m in ("delivered", "actions", "sim_s", "cohesive", "wall_s"):
            a, b = med[n][m], med[base][m]
            parts.append(f"{m} {a / b:.3f}x" if a is not None and b else f"{m} -")
        lines.append(f"{n} / {base}: " + ", ".join(parts))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", help="A:B, seeds A..B-1 (runs the configurations)")
    ap.add_argument("--configs", default="left,two,fence", help=f"of {sorted(CONFIGS)}")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="/tmp/bench_dual", help="directory of the eval outputs")
    ap.add_argument(
        "--from",
        dest="sources",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="a recorded eval output (.json or .csv) for configuration NAME",
    )
    args = ap.parse_args(argv)
    results: dict[str, dict[int, dict[str, Any]]] = {}
    for src in args.sources:
        name, sep, path = src.partition("=")
        if not sep or not name or not path:
            ap.error(f"--from must look like NAME=PATH, got {src!r}")
        results.setdefault(name, {}).update(read_rows(path))  # repeated: seeds merged
    if args.seeds:
        for name in (c.strip() for c in args.configs.split(",") if c.strip()):
            if name not in CONFIGS:
                ap.error(f"unknown configuration {name!r}; valid: {sorted(CONFIGS)}")
            if name not in results:
                path = run_config(name, args.seeds, args.workers, Path(args.out))
                results.setdefault(name, {}).update(read_rows(path))  # repeated: seeds merged
    if not results:
        ap.error("give --seeds (run) or --from NAME=PATH (recorded)")
    print(report(results))


if __name__ == "__main__":
    main()
