"""Dormant particles: resting candies far from anything that moves are frozen (made static).

Bullet only lets a whole simulation island sleep, and a pile of touching candies is one
island (islands are unions of overlapping bounding boxes), so a tool ploughing one end of a
1000-candy pile keeps all 1000 awake, and every candy that drops into the box wakes the
whole heap there. This module puts particles to rest one by one instead: every
``dormancy_check_steps`` physics steps,

- a particle slower than ``dormant_speed_mps`` (its displacement since the last check over
  the time between) that is farther than
  ``dormant_clearance_m`` (horizontally) from every faster particle and from the bounding
  box of every tool and arm link near the table is frozen: its velocity is zeroed and its
  mass set to 0, which makes it a static body in Bullet (no integration, no solver rows
  against other static bodies, no island merging) that keeps its pose, is still seen by the
  camera and still stops what runs into it;
- a particle in a contact pressed harder than ``dormant_wake_force_n`` (about three candy
  weights: more than resting on the table or on another candy gives) counts as moving, even
  when slow: the particles of a jammed pile ahead of the tool carry the push along force
  chains while barely moving;
- a frozen particle that comes within that clearance of something moving, or is pressed by
  an awake body, gets its mass and inertia back and is woken, before anything can reach it:
  in one check interval (``6 / 180 s``) a candy at 0.9 m/s travels 3 cm, the tool 1.7 mm,
  and a force chain wakes a frozen candy it reaches at the next check;
- a frozen particle inside the box below the table plane stays frozen: nothing on the table
  can reach it again (delivered candies cannot come back over the gate), and a candy dropping
  in lands on it as on a heap.

With ``dormant_pairs_filtered`` (the default) a frozen particle is also taken out of the
pair search against every other static body (the table, the walls, the other frozen
particles: collision group ``FROZEN_GROUP``, which their masks exclude) and put to sleep:
Bullet keeps testing, and reporting contacts of, pairs of two static bodies, which cost a
frozen 1000-candy pile 1.7 ms a step (1028 contacts) and 0.06-0.1 ms without them (28
contacts). Moving bodies (awake particles, tools) still meet it; when woken it gets the
default group and mask of a dynamic body back, and its contacts with the table are found
again in the next step (from scratch: their warm-start impulse is not kept).

"Near" is tested on a grid of 5 mm cells: a particle counts as near when its cell lies
within the clearance plus one cell diagonal of a cell that holds something moving, which
includes every point within the clearance (and some up to 1.4 cm farther: it wakes a few too
many, never too few).
The frozen particles' poses are those Bullet keeps, so observations and rendering read them
as before.
"""

from __future__ import annotations

from collections.abc import Iterable

import cv2
import numpy as np

from planner.workspace import Workspace
from twin.physics import PhysicsSettings

GRID_CELL_M = 0.005
"""Cell size of the grid on which "near something moving" is tested, metres."""

TOOL_NEAR_TABLE_M = 0.05
"""A tool or arm link whose bounding box starts lower than this above the table can touch
candies (a candy is 13 mm tall, a heap a few candies): it keeps the candies near it awake."""


FROZEN_GROUP = 2
"""Collision group of a frozen particle: Bullet's ``StaticFilter``, the group of the table,
walls and box (fixed bodies); its mask excludes that group, so no pair with them is made."""
FROZEN_MASK = -1 ^ FROZEN_GROUP
AWAKE_GROUP, AWAKE_MASK = 1, -1
"""Bullet's ``DefaultFilter`` and ``AllFilter``: what PyBullet gives a dynamic body."""


class Dormancy:
    """Freezes and wakes the particles of one built world.

    Args:
        client: the cell's BulletClient.
        particles: (n,) particle body ids.
        movers: (body id, link indices) of everything that moves on its own (tools, arms).
        ws: the cell geometry (table and box extents, metres).
        physics: the settings (``dormant_*``, ``dormancy_check_steps``, ``time_step_s``).
    """

    def __init__(
        self,
        client,
        particles: np.ndarray,
        movers: Iterable[tuple[int, tuple[int, ...]]],
        ws: Workspace,
        physics: PhysicsSettings,
    ) -> None:
        self._c = client
        self._ids = [int(b) for b in particles]
        self._links = [(int(b), int(link)) for b, links in movers for link in links]
        self._ws = ws
        self._speed = physics.dormant_speed_mps
        self._every = physics.dormancy_check_steps
        self._count = 0
        self._since = 1  # physics steps since the positions were read
        self._dt = physics.time_step_s
        self._pose = client.getBasePositionAndOrientation
        self._contacts = client.getContactPoints
        n = len(self._ids)
        info = [client.getDynamicsInfo(b, -1) for b in self._ids]
        self._mass = [float(i[0]) for i in info]
        self._inertia = [list(i[2]) for i in info]
        self.frozen = np.zeros(n, dtype=bool)
        self._pos = np.array([self._c.getBasePositionAndOrientation(b)[0] for b in self._ids])
        self._force = physics.dormant_wake_force_n
        self._index = np.full(max(self._ids, default=0) + 1, -1)  # body id -> particle
        self._index[self._ids] = np.arange(n)
        clearance = physics.dormant_clearance_m
        self._cell = GRID_CELL_M
        self._lo = np.array([ws.table_x[0], min(ws.table_y[0], ws.box_y[0])]) - clearance
        hi = np.array([ws.box_x[1], max(ws.table_y[1], ws.box_y[1])]) + clearance
        self._shape = tuple(int(k) for k in np.ceil((hi - self._lo) / self._cell).astype(int) + 1)
        # two points within the clearance lie in cells whose centres are at most
        # clearance + one cell diagonal apart
        r = clearance / self._cell + np.sqrt(2.0)
        k = int(np.ceil(r))
        dx, dy = np.mgrid[-k : k + 1, -k : k + 1]
        self._kernel = (dx * dx + dy * dy <= r * r).astype(np.uint8)
        self._aabb = client.getAABB
        self._filtered = physics.dormant_pairs_filtered
        self._k = k

    @property
    def awake(self) -> np.ndarray:
        """Indices of the particles that are simulated (not frozen)."""
        return np.flatnonzero(~self.frozen)

    def tick(self) -> None:
        """Count one physics step; every ``dormancy_check_steps`` steps, :meth:`update`."""
        self._count += 1
        if self._count >= self._every:
            self._since, self._count = self._count, 0
            self.update()

    def update(self) -> None:
        """Freeze the resting particles far from motion; wake the frozen ones near it."""
        awake = self.awake
        pose, ids = self._pose, self._ids
        before = self._pos[awake]
        if len(awake):
            self._pos[awake] = [pose(ids[i])[0] for i in awake]
        step = np.linalg.norm(self._pos[awake] - before, axis=1)
        moving = self._loaded()
        moving[awake] |= step >= self._speed * self._dt * self._since
        near = self._near(moving)
        cells, inside = self._cells(self._pos)
        is_near = np.ones(len(self._ids), dtype=bool)  # off the grid: never frozen
        is_near[inside] = near[cells[inside, 0], cells[inside, 1]]
        delivered = self._ws.in_box(self._pos[:, :2]) & (self._pos[:, 2] < 0.0)
        for i in np.flatnonzero(self.frozen & (is_near | moving) & ~delivered):
            self._wake(int(i))
        for i in np.flatnonzero(~self.frozen & ~moving & ~is_near):
            self._freeze(int(i))

    # -- internals ------------------------------------------------------------------------
    def _loaded(self) -> np.ndarray:
        """(n,) particles in a contact whose normal force exceeds the wake force: pushed,
        squeezed or pressed by something, whether or not they move (a frozen one is then
        pressed by an awake body: static pairs have no contacts)."""
        out = np.zeros(len(self._ids), dtype=bool)
        contacts = self._contacts()
        pairs = [(cp[1], cp[2]) for cp in contacts if cp[9] > self._force]
        if pairs:
            bodies = np.array(pairs, dtype=int).ravel()
            bodies = bodies[(bodies >= 0) & (bodies < len(self._index))]
            hit = self._index[bodies]
            out[hit[hit >= 0]] = True
        return out

    def _cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(grid cell (n, 2) of each point, whether it lies on the grid (n,))."""
        cells = np.floor((xy[:, :2] - self._lo) / self._cell).astype(int)
        inside = (
            (cells[:, 0] >= 0)
            & (cells[:, 1] >= 0)
            & (cells[:, 0] < self._shape[0])
            & (cells[:, 1] < self._shape[1])
        )
        return cells, inside

    def _near(self, moving: np.ndarray) -> np.ndarray:
        """Grid of the cells within the clearance of a moving particle or of the bounding box
        of a low tool or arm link (a superset: see the module docstring)."""
        grid = np.zeros(self._shape, dtype=np.uint8)
        cells, inside = self._cells(self._pos[moving])
        grid[cells[inside, 0], cells[inside, 1]] = 1
        aabb = self._aabb
        boxes = [aabb(b, link) for b, link in self._links]
        low = [(lo[0], lo[1], hi[0], hi[1]) for lo, hi in boxes if lo[2] <= TOOL_NEAR_TABLE_M]
        if low:
            corners = np.array(low).reshape(-1, 2)  # (lo, hi) of each box, one after the other
            cells = np.floor((corners - self._lo) / self._cell).astype(int).reshape(-1, 2, 2)
            top = np.array(self._shape) - 1
            for a, b in cells:
                if (b >= 0).all() and (a <= top).all():
                    a, b = np.clip(a, 0, top), np.clip(b, 0, top)
                    grid[a[0] : b[0] + 1, a[1] : b[1] + 1] = 1
        return _dilate_marked(grid, self._kernel, self._k)

    def _freeze(self, i: int) -> None:
        b = self._ids[i]
        self._c.resetBaseVelocity(b, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        self._c.changeDynamics(b, -1, mass=0.0)
        if self._filtered:
            self._c.setCollisionFilterGroupMask(b, -1, FROZEN_GROUP, FROZEN_MASK)
            self._c.changeDynamics(b, -1, activationState=self._c.ACTIVATION_STATE_SLEEP)
        self.frozen[i] = True

    def _wake(self, i: int) -> None:
        b = self._ids[i]
        if self._filtered:
            self._c.setCollisionFilterGroupMask(b, -1, AWAKE_GROUP, AWAKE_MASK)
        self._c.changeDynamics(
            b,
            -1,
            mass=self._mass[i],
            localInertiaDiagonal=self._inertia[i],
            activationState=self._c.ACTIVATION_STATE_WAKE_UP,
        )
        self._c.resetBaseVelocity(b, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        self.frozen[i] = False


def _dilate_marked(grid: np.ndarray, kernel: np.ndarray, k: int) -> np.ndarray:
    """``cv2.dilate(grid, kernel)`` as bool, computed on the bounding box of the marked
    cells grown by the kernel's half-width ``k`` (the rest stays 0): the same result,
    without dilating the mostly empty grid."""
    rows = np.flatnonzero(grid.any(axis=1))
    out = np.zeros(grid.shape, dtype=bool)
    if len(rows) == 0:
        return out
    cols = np.flatnonzero(grid.any(axis=0))
    r0, r1 = max(rows[0] - k, 0), min(rows[-1] + k + 1, grid.shape[0])
    c0, c1 = max(cols[0] - k, 0), min(cols[-1] + k + 1, grid.shape[1])
    roi = np.ascontiguousarray(grid[r0:r1, c0:c1])
    out[r0:r1, c0:c1] = cv2.dilate(roi, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
    return out
