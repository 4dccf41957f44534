"""Do today's loop perception results equal a baseline revision's, bit for bit, on twin frames?

For each development seed (default 0..59, below the test and held-out seeds) and particle
kind, a cell is reset as ``bench_perception_accuracy`` resets it (count 74..500 and layout
drawn from the seed), rendered once, and perceived through the ``ideal`` camera and the
seed's ``realistic`` camera by today's loop path (``twin.perceive.centres_from_image``, then
``perceive``) and by the baseline revision's (``bench_perception_baseline``: its ``planner``
package imported beside today's). Printed per kind and preset: the frames whose centres
are identical, and those whose scenes are identical too (every group's particles,
contour, Fourier coefficients, area, occupied area, centroid and cohesion). A speed change
that keeps results must print every frame identical.

Run: ``.venv/bin/python benchmarks/bench_perception_same.py [--baseline main]
[--seeds 0:60] [--kinds candy,pale,dark]``. About two seconds per seed and kind here.
"""

from __future__ import annotations

import argparse
import importlib

import numpy as np
from bench_perception_baseline import _rebuilt, baseline_package

from twin.camera_effects import apply_effects, draw_effects
from twin.cell import CellConfig, HerdingCell
from twin.kinds import KIND_NAMES
from twin.perceive import centres_from_image, perceive
from twin.scenarios import LAYOUTS


def same_scene(a: object, b: object) -> bool:
    """True when two scenes (or two Nones) hold exactly the same groups."""
    if a is None or b is None:
        return a is None and b is None
    ga, gb = a.groups, b.groups  # type: ignore[attr-defined]
    if len(ga) != len(gb):
        return False
    for x, y in zip(ga, gb, strict=True):
        if not (
            np.array_equal(x.particles, y.particles)
            and np.array_equal(x.contour, y.contour)
            and np.array_equal(x.fourier.coefficients, y.fourier.coefficients)
            and x.area == y.area
            and x.occupied_area == y.occupied_area
            and np.array_equal(x.centroid, y.centroid)
            and x.cohesion.to_dict() == y.cohesion.to_dict()
        ):
            return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default="main", metavar="REV")
    parser.add_argument("--seeds", default="0:60", metavar="A:B")
    parser.add_argument("--kinds", default=",".join(KIND_NAMES))
    args = parser.parse_args()
    a, b = (int(x) for x in args.seeds.split(":"))
    baseline_package(args.baseline)  # imported as pbase
    base_scene = importlib.import_module("pbase.camera_scene")
    base_cal = importlib.import_module("pbase.calibration").CameraCalibration
    base_ws = importlib.import_module("pbase.workspace").Workspace
    print(f"seeds {a}..{b - 1}, today against {args.baseline}: frames identical")
    print(f"{'kind':6s} {'camera':9s} {'frames':>6s} {'same centres':>13s} {'same scenes':>12s}")
    for kind in args.kinds.split(","):
        tally = {"ideal": [0, 0, 0], "realistic": [0, 0, 0]}
        for seed in range(a, b):
            rng = np.random.default_rng([seed, 99])
            n = int(rng.integers(74, 501))
            layout = LAYOUTS[int(rng.integers(len(LAYOUTS)))]
            with HerdingCell(CellConfig(particles=n, layout=layout, particle_kind=kind)) as cell:
                cell.reset(seed=seed)
                frame, ideal, ws = cell.render(), cell.calibration, cell.workspace
                K = cell.camera.spec.K
            effects = draw_effects("realistic", np.random.default_rng([seed, 17]))
            seen = apply_effects(frame, effects, K, np.random.default_rng([seed, 17, 1]))
            realistic = type(ideal)(ideal.H_table_pixel, K, effects.distortion)
            for preset, image, cal in (("ideal", frame, ideal), ("realistic", seen, realistic)):
                ours_c = centres_from_image(image, cal, ws)
                ours = perceive(ours_c, ws, 5).scene
                bcal, bws = _rebuilt(cal, base_cal), _rebuilt(ws, base_ws)
                theirs_c = base_scene.centres_from_image(image, bcal, bws)
                theirs = base_scene.perceive(theirs_c, bws, 5).scene
                row = tally[preset]
                row[0] += 1
                row[1] += int(np.array_equal(ours_c, theirs_c))
                row[2] += int(same_scene(ours, theirs))
        for preset, (frames, centres, scenes) in tally.items():
            print(f"{kind:6s} {preset:9s} {frames:6d} {centres:13d} {scenes:12d}", flush=True)


if __name__ == "__main__":
    main()
