"""Perception accuracy on the twin camera's frames: ideal and realistic, every particle kind.

For each seed of a held-out range (default the test seeds 1000..1099, never tuned on), a
cell is reset with a particle count drawn from 74..500 and a layout drawn from the seed,
rendered once, and perceived as the loop perceives (``twin.perceive.centres_from_image``:
the table's region and the lens distortion from the calibration, particles in the box
dropped) through the ``ideal`` camera and through a ``realistic`` camera drawn from the
seed (``twin.camera_effects``). Truth: the particles resting on the table. Printed per
kind and preset: the frames whose count is within 2 % of the truth, the worst count
error, and the median over frames of each frame's median centre error (each true centre
to the nearest detection, table frame, millimetres).

Run: ``.venv/bin/python benchmarks/bench_perception_accuracy.py [--seeds 1000:1100]
[--kinds candy,pale,dark] [--layout near_wall] [--misses]`` (``--misses`` lists each frame off
target with its particle count, layout and drawn camera effects; ``--layout`` fixes the
layout of every frame). Development frames are seeds below 1000; 1050 and above are the
lead's held-out frames. About a second per frame on this machine.
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from twin.camera_effects import apply_effects, draw_effects
from twin.cell import CellConfig, HerdingCell
from twin.kinds import KIND_NAMES
from twin.perceive import centres_from_image
from twin.scenarios import LAYOUTS


def frame_errors(image, calibration, workspace, truth) -> tuple[float, float]:  # noqa: ANN001
    """(relative count error, median centre error in mm) of one frame."""
    found = centres_from_image(image, calibration, workspace)
    count = abs(found.shape[0] - truth.shape[0]) / truth.shape[0]
    if found.shape[0] == 0:
        return count, float("inf")
    d = np.linalg.norm(truth[:, None, :] - found[None, :, :], axis=2).min(axis=1)
    return count, 1e3 * float(np.median(d))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1000:1100", metavar="A:B")
    parser.add_argument("--kinds", default=",".join(KIND_NAMES))
    parser.add_argument(
        "--layout",
        default=None,
        choices=LAYOUTS,
        help="one layout for every frame (default: drawn)",
    )
    parser.add_argument(
        "--misses", action="store_true", help="list each frame off by more than 2 %% or 1 mm"
    )
    args = parser.parse_args()
    a, b = (int(x) for x in args.seeds.split(":"))
    kinds = args.kinds.split(",")
    print(f"seeds {a}..{b - 1}, particles 74..500 per seed, layouts drawn per seed")
    print(f"{'kind':6s} {'camera':9s} {'frames':>6s} {'count within 2 %':>17s} "
          f"{'worst count err':>16s} {'median centre err':>18s}")  # fmt: skip
    for kind in kinds:
        results: dict[str, list[tuple[float, float]]] = {"ideal": [], "realistic": []}
        for seed in range(a, b):
            rng = np.random.default_rng([seed, 99])
            n = int(rng.integers(74, 501))
            layout = LAYOUTS[int(rng.integers(len(LAYOUTS)))]
            layout = args.layout or layout  # the draw above keeps the seeds' other draws
            config = CellConfig(particles=n, layout=layout, particle_kind=kind)
            with HerdingCell(config) as cell:
                obs, _ = cell.reset(seed=seed)
                frame = cell.render()
                truth = obs.particles[obs.on_table, :2]
                ws, ideal_calibration = cell.workspace, cell.calibration
                K = cell.camera.spec.K
            results["ideal"].append(frame_errors(frame, ideal_calibration, ws, truth))
            effects = draw_effects("realistic", np.random.default_rng([seed, 17]))
            seen = apply_effects(frame, effects, K, np.random.default_rng([seed, 17, 1]))
            calibration = type(ideal_calibration)(
                ideal_calibration.H_table_pixel, K, effects.distortion
            )
            results["realistic"].append(frame_errors(seen, calibration, ws, truth))
            for preset in ("ideal", "realistic"):
                count, centre = results[preset][-1]
                if args.misses and (count > 0.02 or centre > 1.0):
                    print(f"  miss: {kind} {preset} seed {seed} {layout} {truth.shape[0]} "
                          f"particles: count {100 * count:.1f} % off, centre {centre:.3f} mm; "
                          f"{effects if preset == 'realistic' else ''}", flush=True)  # fmt: skip
        for preset, rows in results.items():
            counts = [c for c, _ in rows]
            within = sum(c <= 0.02 for c in counts)
            centre = statistics.median(e for _, e in rows)
            share = 100 * within / len(rows)
            print(f"{kind:6s} {preset:9s} {len(rows):6d} {within:11d} ({share:3.0f} %) "
                  f"{100 * max(counts):15.1f}% {centre:15.3f} mm", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
