"""Where the candies that were not delivered lie at the end of one herd episode, and how the
box filled (a diagnostic for piles of 500-1000; table frame, metres).

Runs one closed-loop episode (``twin.rollout.EpisodeRunner``) and, as the cell closes, reads
every candy's true position: the candies neither on the table nor delivered are split into
those resting on the heap inside the box's footprint above the table plane (``in_box``
counts only candies below it: ``twin.cell``) and those off each free edge of the table; the
delivered heap is profiled along x (count and highest centre per 2 cm bin from the gate).

Measured (arms, herd, 160-action budget, development seeds): every 500-candy episode ended
``done`` with nothing on the table and 475-486 delivered (seeds 0, 1 and 10..29, where seed 28
alone ran out of actions with 3 on the table); at seed 1 13 of
the 17 undelivered lay on the heap at x 0.22-0.26 (z 0-0.013), the box full to the table plane
from the gate to x 0.28 and nearly empty beyond 0.30 (pushes end 2.5 cm past the gate plane),
4 off the right edge.

Run: ``.venv/bin/python benchmarks/box_fill.py --seed 1 --particles 500 --max-actions 160``.
"""

from __future__ import annotations

import argparse

import numpy as np

import twin.rollout as rollout
from planner.workspace import Workspace
from twin.cell import HerdingCell
from twin.episode import EpisodeConfig


def split_undelivered(pos: np.ndarray, ws: Workspace) -> dict[str, int]:
    """Counts of the candies (positions (n, 3), table frame, m) that are neither delivered
    (in the box footprint below the table plane) nor on the table (over its top, above the
    plane): ``over_box`` (in the footprint, above the plane), ``back``, ``right`` (y min),
    ``left`` (y max) off those free edges, ``other`` (anywhere else, e.g. beside the box)."""
    xy, z = pos[:, :2], pos[:, 2]
    footprint = ws.in_box(xy)
    delivered = footprint & (z < 0.0)
    on_table = ws.on_table(xy) & (z > 0.0) & ~delivered
    rest = ~delivered & ~on_table
    over = rest & footprint
    back = rest & ~over & (xy[:, 0] < ws.table_x[0])
    right = rest & ~over & ~back & (xy[:, 1] < ws.table_y[0])
    left = rest & ~over & ~back & (xy[:, 1] > ws.table_y[1])
    other = rest & ~(over | back | right | left)
    return {
        "over_box": int(over.sum()),
        "back": int(back.sum()),
        "right": int(right.sum()),
        "left": int(left.sum()),
        "other": int(other.sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--particles", type=int, default=500)
    ap.add_argument("--max-actions", type=int, default=160)
    ap.add_argument("--max-sim-time", type=float, default=1500.0)
    args = ap.parse_args()
    ends: list[np.ndarray] = []

    class Cell(HerdingCell):
        def __exit__(self, *exc: object) -> None:
            c = self.client
            ends.append(
                np.array(
                    [c.getBasePositionAndOrientation(int(b))[0] for b in self._world.particles]
                )
            )
            super().__exit__(*exc)

    rollout.HerdingCell = Cell  # type: ignore[misc]
    cfg = EpisodeConfig(
        seed=args.seed,
        particles=args.particles,
        max_actions=args.max_actions,
        max_sim_time_s=args.max_sim_time,
    )
    runner = rollout.EpisodeRunner(cfg)
    row = runner.run().row
    ws = runner.cell_config.workspace
    pos = ends[0]
    keys = ("success", "particles_in_box", "particles_lost", "particles_on_table", "actions")
    print({k: row.get(k) for k in keys}, "stop:", row.get("stop_reason"))
    print("not delivered, not on the table:", split_undelivered(pos, ws))
    delivered = pos[ws.in_box(pos[:, :2]) & (pos[:, 2] < 0.0)]
    print(f"delivered heap along x (box floor at z = {-ws.box_depth_m:.3f} m):")
    for x0 in np.arange(ws.gate_x, ws.box_x[1], 0.02):
        m = (delivered[:, 0] >= x0) & (delivered[:, 0] < x0 + 0.02)
        top = f"{delivered[m, 2].max():+.3f}" if m.any() else "  -   "
        print(f"  x {x0:.2f}-{x0 + 0.02:.2f}: {int(m.sum()):4d} candies, highest centre z {top}")


if __name__ == "__main__":
    main()
