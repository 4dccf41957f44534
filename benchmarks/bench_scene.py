"""Benchmark of the loop's "every group's scene" stage against an earlier revision.

``scene_from_particles`` at the loop's 6 pixels per radius (``twin.perceive.perceive``) on
the centres the twin's camera sees in the cell's three layouts (140 candies, ideal and
realistic camera, seed 0, plus ``--jitter`` perturbed copies of each: centres moved and some
dropped, so scenes of several groups are timed too), against the same function of a
baseline revision (default ``percep3``). The baseline's scene modules (scene, outline,
outline_raster, fourier, cohesion) are extracted with ``git show`` into a temporary package
and imported beside today's, and the two take turns call by call, so both are measured under
the same load. Every scene is also compared field by field (contours, Fourier
coefficients, areas, centroids, cohesion): the figure is only worth something if they match.

Run: ``.venv/bin/python benchmarks/bench_scene.py [--baseline percep3] [--repeats 200]``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from planner.scene import Scene, scene_from_particles

MODULES = ("scene", "outline", "outline_raster", "fourier", "cohesion")


def baseline_scene(revision: str, root: Path, into: Path):  # noqa: ANN201
    """``scene_from_particles`` of ``revision``: its scene modules as package ``sbase``."""
    package = into / "sbase"
    package.mkdir()
    (package / "__init__.py").write_text("")
    pattern = re.compile(r"planner\.(" + "|".join(MODULES) + r")\b")
    for name in MODULES:
        source = subprocess.run(
            ["git", "show", f"{revision}:planner/{name}.py"],
            cwd=root,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        (package / f"{name}.py").write_text(pattern.sub(r"sbase.\1", source))
    sys.path.insert(0, str(into))
    return importlib.import_module("sbase.scene").scene_from_particles


def frames(jitter: int) -> list[tuple[str, np.ndarray, float]]:
    """(label, centres (n, 2) metres in the table frame, radius m) seen by the twin."""
    from twin.cell import CellConfig, HerdingCell
    from twin.perceive import centres_from_image

    rng = np.random.default_rng(0)
    out = []
    for preset in ("ideal", "realistic"):
        for layout in ("blob", "subgroups", "string"):
            config = CellConfig(particles=140, layout=layout, camera_preset=preset)
            with HerdingCell(config) as cell:
                cell.reset(seed=0)
                centres = centres_from_image(cell.render(), cell.calibration, cell.workspace)
                radius = cell.workspace.particle_radius_m
            out.append((f"{preset} {layout}", centres, radius))
            for k in range(jitter):
                keep = rng.random(len(centres)) > rng.uniform(0.0, 0.3)
                moved = centres[keep] + rng.normal(0.0, 0.5 * radius, (int(keep.sum()), 2))
                out.append((f"{preset} {layout} jitter {k}", moved, radius))
    return out


def same(a: Scene, b: Scene) -> bool:
    """Whether two scenes hold the same groups, bit for bit."""
    if len(a.groups) != len(b.groups):
        return False
    for g, h in zip(a.groups, b.groups, strict=True):
        pairs = [
            (g.contour, h.contour),
            (g.fourier.coefficients, h.fourier.coefficients),
            (g.centroid, h.centroid),
            (g.particles, h.particles),
            ([g.area, g.occupied_area], [h.area, h.occupied_area]),
            (list(g.cohesion.to_dict().values()), list(h.cohesion.to_dict().values())),
        ]
        if not all(np.array_equal(x, y) for x, y in pairs):
            return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default="percep3")
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--jitter", type=int, default=2)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        old = baseline_scene(args.baseline, root, Path(tmp))
        print(
            f"scene_from_particles at 6 px / r, thread CPU medians (ms) of {args.repeats} "
            f"calls each, taking turns; baseline {args.baseline}; load average "
            f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
        )
        ratios = []
        for label, centres, radius in frames(args.jitter):

            def run(fn, c=centres, r=radius):  # noqa: ANN001, ANN202
                return fn(c, r, 5, 64, min_particles=1, pixels_per_radius=6.0)

            identical = same(run(old), run(scene_from_particles))
            times: list[list[float]] = [[], []]
            for _ in range(args.repeats):
                for k, fn in enumerate((old, scene_from_particles)):
                    t0 = time.thread_time()
                    run(fn)
                    times[k].append(time.thread_time() - t0)
            before, after = (1e3 * statistics.median(t) for t in times)
            ratios.append(after / before)
            groups = len(run(scene_from_particles).groups)
            print(
                f"  {label:32s} {groups} group(s): before {before:6.3f} after {after:6.3f} "
                f"after/before {after / before:4.2f}  {'identical' if identical else 'DIFFER'}"
            )
        print(
            f"median after/before {statistics.median(ratios):4.2f}; load average at the end "
            f"{os.getloadavg()[0]:.1f}"
        )


if __name__ == "__main__":
    main()
