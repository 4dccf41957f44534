"""Benchmark of the perception chain: image -> particles -> group contours -> Fourier -> cohesion.

On a 640x480 synthetic image with 140 particles (one loose pile, touching discs included),
OpenCV limited to one thread, this prints the median wall time of

* the chain as the issue states it: segmentation + group contours + the main group's
  Fourier fit + its cohesion (target: at most 3 ms);
* the full scene (``scene_from_image``: every group fitted and measured);
* the stages on their own, and the sim-state path on the same pile (no image);
* the Fourier step against pyefd's elliptic Fourier descriptors (order 5) on the same
  contour, measured alternately in the same run, as a ratio, with the IoU of the two
  reconstructions as a sanity check;
* the same chain on frames of the twin's top-down camera (140 candies in the cell's
  ``blob``, ``subgroups`` and ``string`` layouts; skipped without pybullet). The synthetic
  pile is the harder scene: 31 groups spread over 60 % of the frame, where the cell's
  layouts keep a pile within a quarter of it;
* the loop's whole perception path (``twin.perceive``: detection in the table's region,
  undistortion and homography with the gate-edge rule, every group's scene) on those twin
  frames through the ``ideal`` and the ``realistic`` camera (target: at most 3 ms median at
  140 particles), as the loop runs it (a ``TableTracker`` keeps the table's colour field
  from frame to frame after its drift check) and for an episode's first frame (the field
  fitted anew), against today's path measured in turn in the same run (the saturated-hue
  detection, the homography, every group's scene at 8 pixels per radius, rebuilt from
  today's functions, so it shares the faster disc rasteriser of this branch), with the
  paths' counts. "ours" is a later frame of an episode: the tracker warm (its field kept
  after the drift check, the table's region cached, as in ``twin.rollout``); "first" the
  episode's first frame, cold (no tracker: the field fitted). Below each row, ours split
  into its stages (each measured in turn, the differences of nested calls): the particle
  mask (cells over the region, the tracker's check, the table difference, the gate strip),
  the distance-transform peaks, the on-table rule with the undistortion and homography,
  and every group's scene.

With ``--baseline REV`` (e.g. ``main``) each loop-path row is also timed against that git
revision's loop path (its ``planner`` package extracted beside today's,
``bench_perception_baseline``), in turn in the same run, with the ratio and whether both
found the same centres; ``--loop-only`` prints only the loop-path rows.

Run: ``.venv/bin/python benchmarks/bench_perception.py [--repeats 300] [--particles 140]
[--baseline main] [--loop-only]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

import cv2
import numpy as np

from planner.calibration import pixels_to_table
from planner.cohesion import cohesion_from_fourier
from planner.errors import NoParticlesFound
from planner.fourier import fit_fourier
from planner.outline import outline_groups
from planner.perception import HueRange, SegmentationSettings, detect_particles, particle_mask
from planner.scene import scene_from_image, scene_from_particles
from planner.synthetic import make_scene_image, synthetic_homography


def medians_ms(fns: list[Callable[[], object]], repeats: int) -> list[tuple[float, float]]:
    """Median wall and thread-CPU time of each of ``fns`` in milliseconds.

    The functions take turns (one call of each per round, after two warm-up rounds), so
    on a shared machine whose load drifts they are all measured under the same load. The
    wall time includes waiting for a core; the thread's CPU time is what one core spends
    on the work (it still grows when the other core's work competes for caches).
    """
    for _ in range(2):
        for fn in fns:
            fn()
    wall: list[list[float]] = [[] for _ in fns]
    cpu: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            c0, t0 = time.thread_time(), time.perf_counter()
            fn()
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.thread_time() - c0)
    return [
        (1e3 * statistics.median(w), 1e3 * statistics.median(c))
        for w, c in zip(wall, cpu, strict=True)
    ]


def chain(image: np.ndarray, settings: SegmentationSettings) -> float:
    """Segmentation + contours + main-group Fourier + cohesion; returns the cohesiveness."""
    d = detect_particles(image, settings)
    x, y, w, h = d.roi
    outlines = outline_groups(d.mask[y : y + h, x : x + w], d.centres_px - [x, y], d.radius_px)
    main = outlines[0]
    fc = fit_fourier(main.contour, 5)
    return cohesion_from_fourier(fc, main.occupied_px, 64).cohesiveness


def iou(a: np.ndarray, b: np.ndarray, shape: tuple[int, int]) -> float:
    """Intersection over union of two closed curves (pixel coordinates) rasterised."""
    ma = np.zeros(shape, np.uint8)
    mb = np.zeros(shape, np.uint8)
    cv2.fillPoly(ma, [np.rint(a).astype(np.int32)], 1)
    cv2.fillPoly(mb, [np.rint(b).astype(np.int32)], 1)
    return float((ma & mb).sum() / max((ma | mb).sum(), 1))


def twin_frames(settings: SegmentationSettings, repeats: int) -> None:
    """The chain on rendered frames of the twin's camera, 140 candies per layout."""
    try:
        from twin.cell import CellConfig, HerdingCell
    except ImportError:
        print("twin frames: skipped (pybullet is not installed)")
        return
    frames = {}
    for layout in ("blob", "subgroups", "string"):
        with HerdingCell(CellConfig(particles=140, layout=layout)) as cell:
            cell.reset(seed=0)
            frames[layout] = cell.render()
    timings = medians_ms([lambda f=f: chain(f, settings) for f in frames.values()], repeats)
    for (layout, frame), (wall, cpu) in zip(frames.items(), timings, strict=True):
        d = detect_particles(frame, settings)
        print(
            f"chain on a twin frame, {layout:9s}: {wall:6.3f} ms wall {cpu:6.3f} ms cpu "
            f"({d.centres_px.shape[0]} particles found, ROI {d.roi[2]}x{d.roi[3]} px)"
        )


def todays_loop_path(image: np.ndarray, H: np.ndarray, ws) -> object:  # noqa: ANN001
    """The loop's perception path before the camera work (main at 2a5db2a), rebuilt from the
    same functions: saturated hues over the whole frame, homography, scene at 8 px / r."""
    try:
        d = detect_particles(image, SegmentationSettings(colours=(HueRange(),)))
    except NoParticlesFound:
        return None
    xy = pixels_to_table(H, d.centres_px)
    xy = xy[ws.on_table(xy, margin_m=-0.002) & ~ws.in_box(xy)]
    return scene_from_particles(xy, ws.particle_radius_m, 5, 64, min_particles=1)


def loop_path(repeats: int, baseline: str | None = None) -> None:
    """The loop's perception path on twin frames, ideal and realistic camera, vs today's
    (and vs revision ``baseline``'s loop path, measured in turn, when given)."""
    try:
        from twin.cell import CellConfig, HerdingCell
        from twin.perceive import centres_from_image, perceive
    except ImportError:
        print("loop path: skipped (pybullet is not installed)")
        return
    from planner.camera_scene import _cached_region, detect_on_table
    from planner.perception import _mask_and_weight
    from planner.table_tracker import TableTracker

    pbase = None
    if baseline is not None:
        from bench_perception_baseline import baseline_package, loop_path_of

        pbase = baseline_package(baseline)

    print(
        "loop path, 140 candies, rows measured in turn (median, ms): ours = as the loop runs "
        "it (table field kept), first = an episode's first frame (field fitted), today = the "
        "saturated-hue path"
    )
    settings = SegmentationSettings()
    for preset in ("ideal", "realistic"):
        for layout in ("blob", "subgroups", "string"):
            config = CellConfig(particles=140, layout=layout, camera_preset=preset)
            with HerdingCell(config) as cell:
                obs, _ = cell.reset(seed=0)
                frame, calibration, ws = cell.render(), cell.calibration, cell.workspace
                truth = int(np.sum(obs.on_table))

            tracker = TableTracker()

            def new(f=frame, c=calibration, w=ws, t=tracker):  # noqa: ANN001, ANN202
                return perceive(centres_from_image(f, c, w, tracker=t), w, 5)

            def first(f=frame, c=calibration, w=ws):  # noqa: ANN001, ANN202
                return perceive(centres_from_image(f, c, w), w, 5)

            def old(f=frame, H=calibration.H_table_pixel, w=ws):  # noqa: ANN001, ANN202
                return todays_loop_path(f, H, w)

            region = _cached_region(calibration, ws, frame.shape[:2])

            def mask_only(f=frame, r=region, t=tracker):  # noqa: ANN001, ANN202
                # what detect_particles itself calls: the weight over its box only
                # (particle_mask pastes it into a full frame, which the loop never pays)
                return _mask_and_weight(f, settings, r, None, t)

            def detection(f=frame, r=region, t=tracker):  # noqa: ANN001, ANN202
                return detect_particles(f, settings, r, None, t)

            def on_table(f=frame, c=calibration, w=ws, t=tracker):  # noqa: ANN001, ANN202
                return detect_on_table(f, c, w, tracker=t)

            fns = [new, first, old, mask_only, detection, on_table]
            if pbase is not None:
                fns.append(loop_path_of(pbase, frame, calibration, ws))
            timed = medians_ms(fns, repeats)
            (nw, nc), (fw, fc), (ow, oc), (_, mc), (_, dc), (_, tc) = timed[:6]
            seen_new, seen_first = new().centres.shape[0], first().centres.shape[0]
            old_scene = old()
            seen_old = 0 if old_scene is None else old_scene.particle_count
            print(f"  {preset:9s} {layout:9s} ours {nw:6.3f} wall {nc:6.3f} cpu | first "
                  f"{fw:6.3f} / {fc:6.3f} | today {ow:6.3f} / {oc:6.3f} | today/ours cpu "
                  f"{oc / nc:4.2f}x, today/first {oc / fc:4.2f}x | found {seen_new} "
                  f"(first {seen_first}, today {seen_old}) of {truth}; field fitted "
                  f"{tracker.fits}x, kept {tracker.reuses}x")  # fmt: skip
            print(f"  {'':9s} {'':9s} ours' split (cpu, ms): mask (cells, table check, "
                  f"difference, strip) {mc:5.3f}, peaks {dc - mc:5.3f}, on the table "
                  f"{tc - dc:5.3f}, groups' scene {nc - tc:5.3f}")  # fmt: skip
            if pbase is not None:
                (bw, bc), base = timed[6], fns[6]()
                same = np.array_equal(base.centres, new().centres)  # type: ignore[attr-defined]
                print(f"  {'':9s} {'':9s} baseline {baseline}: {bw:6.3f} wall {bc:6.3f} cpu, "
                      f"ours/baseline cpu {nc / bc:5.3f}; same centres: {same}")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=300)
    parser.add_argument("--particles", type=int, default=140)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--baseline",
        default=None,
        metavar="REV",
        help="also time this git revision's loop path in turn (e.g. main), with the ratio",
    )
    parser.add_argument(
        "--loop-only", action="store_true", help="only the loop path rows (the twin frames)"
    )
    args = parser.parse_args()
    cv2.setNumThreads(1)
    if args.loop_only:
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(f"OpenCV threads 1, {args.repeats} repeats, load average {load:.1f}")
        loop_path(args.repeats, args.baseline)
        end_load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(f"load average at the end {end_load:.1f}")
        return
    synthetic = make_scene_image(args.particles, seed=args.seed, layout="pile")
    image = synthetic.image
    estimated = SegmentationSettings()
    known = SegmentationSettings(particle_radius_px=synthetic.radius_px)
    r = args.repeats
    scene = scene_from_image(image)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"image {image.shape[1]}x{image.shape[0]}, {args.particles} particles: found "
        f"{scene.particle_count} in {len(scene.groups)} groups (main group "
        f"{scene.main_group.particle_count}), OpenCV threads 1, {r} repeats, "
        f"load average {load:.1f} on {os.cpu_count()} cores"
    )
    rows = [
        ("chain: segment+contours+main Fourier+cohesion", lambda: chain(image, estimated)),
        ("chain, radius configured", lambda: chain(image, known)),
        ("full scene (every group fitted)", lambda: scene_from_image(image)),
        ("  particle mask (table difference)", lambda: particle_mask(image, estimated)),
        ("  detect_particles", lambda: detect_particles(image, estimated)),
    ]
    H = synthetic_homography(image.shape[:2], 1e-3)
    table_centres = pixels_to_table(H, synthetic.centres_px)
    rows.append(
        (
            "sim path: scene_from_particles (same pile)",
            lambda: scene_from_particles(table_centres, 0.006),
        )
    )
    d = detect_particles(image, estimated)
    x, y, w, h = d.roi
    roi, centres = d.mask[y : y + h, x : x + w].copy(), d.centres_px - [x, y]
    rows.append(("  outline_groups", lambda: outline_groups(roi, centres, d.radius_px)))
    contour = outline_groups(roi, centres, d.radius_px)[0].contour
    fc = fit_fourier(contour, 5)
    rows.append(
        (
            "  fit_fourier + cohesion (main group)",
            lambda: cohesion_from_fourier(fit_fourier(contour, 5), 1000.0, 64),
        )
    )
    rows.append(("  cohesion_from_fourier", lambda: cohesion_from_fourier(fc, 1000.0, 64)))
    print(f"{'median of (rows measured in turn)':50s} {'wall':>9s} {'cpu':>9s}")
    for (name, _), (wall, cpu) in zip(rows, medians_ms([fn for _, fn in rows], r), strict=True):
        print(f"{name:50s} {wall:6.3f} ms {cpu:6.3f} ms")

    # Fourier step against pyefd, alternating in the same loop
    import pyefd

    ours, theirs = [], []
    for _ in range(r):
        t0 = time.thread_time()
        fit_fourier(contour, 5)
        t1 = time.thread_time()
        pyefd.elliptic_fourier_descriptors(contour, order=5)
        t2 = time.thread_time()
        ours.append(t1 - t0)
        theirs.append(t2 - t1)
    coeffs = pyefd.elliptic_fourier_descriptors(contour, order=5)
    efd = pyefd.reconstruct_contour(coeffs, pyefd.calculate_dc_coefficients(contour), 400)
    shape = image.shape[:2]
    print(
        f"Fourier fit of the main contour ({contour.shape[0]} points), N = 5, thread CPU: "
        f"ours {1e3 * statistics.median(ours):.3f} ms, pyefd order 5 "
        f"{1e3 * statistics.median(theirs):.3f} ms, pyefd/ours = "
        f"{statistics.median(theirs) / statistics.median(ours):.2f}x; "
        f"IoU of the two reconstructions {iou(fc.sample(400), efd, shape):.4f}"
    )
    twin_frames(estimated, r)
    loop_path(r, args.baseline)
    end_load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average at the end {end_load:.1f}")


if __name__ == "__main__":
    main()
