"""Action-tree speed: build the tree (levels + networkx graph) and search it, k = 5.

Compares, in the same run on the same points:
  * ``build + search``: ``build_action_tree`` + ``candidate_trajectories`` (the planner's own
    one-pass reverse Dijkstra over the networkx graph's adjacency);
  * ``build + networkx Dijkstra``: the same graph searched with ``networkx.dijkstra_path``
    once per farthest point (the straightforward way);
  * ``farthest points``: ``farthest_points`` on a 140-particle group (not part of the target).

Target: tree + Dijkstra for k = 5 at most 0.5 ms median.
Run: ``.venv/bin/python benchmarks/bench_action_tree.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import networkx as nx
import numpy as np

from planner.action_tree import GATE, build_action_tree, candidate_trajectories, farthest_points


def timed(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    particles = rng.normal([-0.12, 0.0], 0.04, size=(140, 2))
    gate = np.array([0.2, 0.0])
    points = farthest_points(particles, particles.mean(axis=0), 0.7, gate)
    assert points.shape[0] == 5

    def ours() -> None:
        candidate_trajectories(build_action_tree(points, gate))

    def with_networkx() -> None:
        tree = build_action_tree(points, gate)
        for j in range(points.shape[0]):
            nodes = nx.dijkstra_path(tree.graph, ("P", j), GATE)
            np.array([tree.graph.nodes[n]["xy"] for n in nodes])

    t_ours = timed(ours, args.repeats)
    t_nx = timed(with_networkx, args.repeats)
    t_fp = timed(lambda: farthest_points(particles, particles.mean(axis=0), 0.7, gate), 500)
    print(f"k = {points.shape[0]}, {args.repeats} repeats, medians")
    print(f"build + search (planner):      {t_ours * 1e3:.3f} ms (target <= 0.5 ms)")
    print(f"build + networkx Dijkstra x5:  {t_nx * 1e3:.3f} ms ({t_nx / t_ours:.2f}x ours)")
    print(f"farthest points, 140 particles: {t_fp * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
