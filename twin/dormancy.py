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
  in one check interval (``6 / 180 s``) a candy at 0.9 m/s travels the 3 cm clearance
  (0.6 m/s with the 2 cm option; candies pushed over the table move below 0.1 m/s:
  ``twin.physics``), the tool 1.7 mm,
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

"Near" is tested on a grid of 5 mm cells first: a particle counts as near when its cell lies
within the clearance plus one cell diagonal of a cell that holds something moving, which
includes every point within the clearance (and some up to 1.4 cm farther: a few too many,
never too few). In a world of at least ``dormant_exact_min_particles`` (300 by default) the
resting particles that test flags are then kept near only when the exact horizontal distance
to a moving particle's centre or to a low tool or link bounding box is at most the
clearance: the grid's slack kept many awake candies of a push through 1000 awake for
nothing, while at 140 a push moves almost all of them anyway (``twin.physics``).
The frozen particles' poses are those Bullet keeps, so observations and rendering read them
as before.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import cv2
import numpy as np
import pybullet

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


EXACT_CHUNK = 256
"""Candidates per block of the exact distance test (a block's distance array is this many
times the movers, kept small)."""


class Dormancy:
    """Freezes and wakes the particles of one built world.

    Args:
        client: the cell's BulletClient.
        particles: (n,) particle body ids.
        movers: (body id, link indices) of everything that moves on its own (tools, arms).
        ws: the cell geometry (table and box extents, metres).
        physics: the settings (``dormant_*``, ``dormancy_check_steps``, ``time_step_s``).

    An update runs every few physics steps, so its own cost counts: PyBullet is called
    directly with the client id (not through ``BulletClient``, which builds a new partial
    at every attribute access), the grid is built and dilated only over the marked cells'
    region, and the tools' and links' boxes are gridded in plain floats. The decisions are
    those of the straightforward version (the same floating-point operations on the same
    values; tested against it).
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
        cid = client._client
        self._cid = cid
        self._ids = [int(b) for b in particles]
        self._links = [(int(b), int(link)) for b, links in movers for link in links]
        self._ws = ws
        self._speed = physics.dormant_speed_mps
        self._every = physics.dormancy_check_steps
        self._count = 0
        self._since = 1  # physics steps since the positions were read
        self._dt = physics.time_step_s
        n = len(self._ids)
        info = [pybullet.getDynamicsInfo(b, -1, cid) for b in self._ids]
        self._mass = [float(i[0]) for i in info]
        self._inertia = [list(i[2]) for i in info]
        self.frozen = np.zeros(n, dtype=bool)
        self._pos = np.array(
            [pybullet.getBasePositionAndOrientation(b, cid)[0] for b in self._ids]
        ).reshape(n, 3)
        self._force = physics.dormant_wake_force_n
        self._index = np.full(max(self._ids, default=0) + 1, -1)  # body id -> particle
        self._index[self._ids] = np.arange(n)
        clearance = physics.dormant_clearance_m
        self._cell = GRID_CELL_M
        self._lo = np.array([ws.table_x[0], min(ws.table_y[0], ws.box_y[0])]) - clearance
        self._lo_xy = (float(self._lo[0]), float(self._lo[1]))
        hi = np.array([ws.box_x[1], max(ws.table_y[1], ws.box_y[1])]) + clearance
        self._shape = tuple(int(k) for k in np.ceil((hi - self._lo) / self._cell).astype(int) + 1)
        # two points within the clearance lie in cells whose centres are at most
        # clearance + one cell diagonal apart
        r = clearance / self._cell + np.sqrt(2.0)
        k = int(np.ceil(r))
        dx, dy = np.mgrid[-k : k + 1, -k : k + 1]
        self._kernel = (dx * dx + dy * dy <= r * r).astype(np.uint8)
        self._filtered = physics.dormant_pairs_filtered
        self._exact = n >= physics.dormant_exact_min_particles
        self._clearance = clearance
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
        pos, frozen = self._pos, self.frozen
        awake = np.flatnonzero(~frozen)
        moving = self._loaded()
        if len(awake):
            before = pos[awake]
            pose, ids, cid = pybullet.getBasePositionAndOrientation, self._ids, self._cid
            pos[awake] = [pose(ids[i], cid)[0] for i in awake.tolist()]
            step = np.linalg.norm(pos[awake] - before, axis=1)
            moving[awake] |= step >= self._speed * self._dt * self._since
        cells, inside = self._cells(pos)
        is_near = ~inside  # off the grid: never frozen
        boxes = self._low_aabbs()
        self._mark_near(cells, inside, moving, self._box_cells(boxes), is_near)
        if self._exact:
            self._keep_within(pos, inside, moving, boxes, is_near)
        delivered = self._ws.in_box(pos[:, :2]) & (pos[:, 2] < 0.0)
        for i in np.flatnonzero(frozen & (is_near | moving) & ~delivered).tolist():
            self._wake(i)
        for i in np.flatnonzero(~frozen & ~moving & ~is_near).tolist():
            self._freeze(i)

    # -- internals ------------------------------------------------------------------------
    def _loaded(self) -> np.ndarray:
        """(n,) particles in a contact whose normal force exceeds the wake force: pushed,
        squeezed or pressed by something, whether or not they move (a frozen one is then
        pressed by an awake body: static pairs have no contacts)."""
        out = np.zeros(len(self._ids), dtype=bool)
        force = self._force
        contacts = pybullet.getContactPoints(-1, -1, -2, -2, self._cid)
        pairs = [(cp[1], cp[2]) for cp in contacts if cp[9] > force]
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

    def _low_aabbs(self) -> list[tuple]:
        """Bounding boxes ((lo xyz), (hi xyz)), table frame, metres, of the tools and arm
        links low enough to touch candies now (``TOOL_NEAR_TABLE_M``)."""
        aabb, cid = pybullet.getAABB, self._cid
        boxes = [aabb(b, link, cid) for b, link in self._links]
        return [(lo, hi) for lo, hi in boxes if lo[2] <= TOOL_NEAR_TABLE_M]

    def _keep_within(
        self,
        pos: np.ndarray,
        inside: np.ndarray,
        moving: np.ndarray,
        boxes: list[tuple],
        near: np.ndarray,
    ) -> None:
        """Clear ``near`` (n,) for the resting particles on the grid that the grid test
        flagged but that lie farther (horizontally) than the clearance from every moving
        particle on the grid and every box of ``boxes`` (``_low_aabbs``): the exact rule, of
        which the grid test is the cheap superset. ``pos``: (n, 3) positions, metres."""
        q = np.flatnonzero(near & inside & ~moving)
        if len(q) == 0:
            return
        xy = pos[q, :2]
        c2 = self._clearance * self._clearance
        hit = np.zeros(len(q), dtype=bool)
        for lo, hi in boxes:
            dx = np.maximum(np.maximum(lo[0] - xy[:, 0], xy[:, 0] - hi[0]), 0.0)
            dy = np.maximum(np.maximum(lo[1] - xy[:, 1], xy[:, 1] - hi[1]), 0.0)
            hit |= dx * dx + dy * dy <= c2
        movers = pos[moving & inside, :2]
        rest = np.flatnonzero(~hit)
        if len(movers) and len(rest):
            for k in range(0, len(rest), EXACT_CHUNK):
                part = rest[k : k + EXACT_CHUNK]
                d = xy[part, None, :] - movers[None, :, :]
                hit[part] = (np.einsum("ijk,ijk->ij", d, d) <= c2).any(axis=1)
        near[q] = hit

    def _box_cells(self, boxes: Iterable[tuple]) -> list[tuple[int, int, int, int]]:
        """Grid cell ranges (row0, row1, col0, col1), inclusive and clipped to the grid, of
        the bounding boxes ((lo xyz), (hi xyz)), table frame, metres, low enough to touch
        candies (``TOOL_NEAR_TABLE_M``) that overlap the grid."""
        x0, y0 = self._lo_xy
        cell = self._cell
        top0, top1 = self._shape[0] - 1, self._shape[1] - 1
        out = []
        for lo, hi in boxes:
            if lo[2] > TOOL_NEAR_TABLE_M:
                continue
            a0, a1 = math.floor((lo[0] - x0) / cell), math.floor((lo[1] - y0) / cell)
            b0, b1 = math.floor((hi[0] - x0) / cell), math.floor((hi[1] - y0) / cell)
            if b0 >= 0 and b1 >= 0 and a0 <= top0 and a1 <= top1:
                out.append((max(a0, 0), min(b0, top0), max(a1, 0), min(b1, top1)))
        return out

    def _mark_near(
        self,
        cells: np.ndarray,
        inside: np.ndarray,
        moving: np.ndarray,
        boxes: list[tuple[int, int, int, int]],
        out: np.ndarray,
    ) -> None:
        """Set ``out`` (n,) for the particles on the grid (``cells``, ``inside``:
        ``_cells``) whose cell lies within the clearance of a moving particle's cell or of
        one of the cell ranges ``boxes`` (``_box_cells``; a superset: see the module
        docstring). The grid is built and dilated only over the marked cells' region grown
        by the kernel's half-width: the cells of the whole grid's dilation (tested)."""
        marked = cells[moving & inside]
        if len(marked) == 0 and not boxes:
            return
        rows = [int(marked[:, 0].min()), int(marked[:, 0].max())] if len(marked) else []
        cols = [int(marked[:, 1].min()), int(marked[:, 1].max())] if len(marked) else []
        for a0, b0, a1, b1 in boxes:
            rows += (a0, b0)
            cols += (a1, b1)
        k = self._k
        r0, r1 = max(min(rows) - k, 0), min(max(rows) + k + 1, self._shape[0])
        c0, c1 = max(min(cols) - k, 0), min(max(cols) + k + 1, self._shape[1])
        grid = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        grid[marked[:, 0] - r0, marked[:, 1] - c0] = 1
        for a0, b0, a1, b1 in boxes:
            grid[a0 - r0 : b0 - r0 + 1, a1 - c0 : b1 - c0 + 1] = 1
        near = cv2.dilate(grid, self._kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        q = np.flatnonzero(
            inside
            & (cells[:, 0] >= r0)
            & (cells[:, 0] < r1)
            & (cells[:, 1] >= c0)
            & (cells[:, 1] < c1)
        )
        out[q] = near[cells[q, 0] - r0, cells[q, 1] - c0] > 0

    def _freeze(self, i: int) -> None:
        b, cid = self._ids[i], self._cid
        pybullet.resetBaseVelocity(b, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)
        pybullet.changeDynamics(b, -1, mass=0.0, physicsClientId=cid)
        if self._filtered:
            pybullet.setCollisionFilterGroupMask(b, -1, FROZEN_GROUP, FROZEN_MASK, cid)
            pybullet.changeDynamics(
                b, -1, activationState=pybullet.ACTIVATION_STATE_SLEEP, physicsClientId=cid
            )
        self.frozen[i] = True

    def _wake(self, i: int) -> None:
        b, cid = self._ids[i], self._cid
        if self._filtered:
            pybullet.setCollisionFilterGroupMask(b, -1, AWAKE_GROUP, AWAKE_MASK, cid)
        pybullet.changeDynamics(
            b,
            -1,
            mass=self._mass[i],
            localInertiaDiagonal=self._inertia[i],
            activationState=pybullet.ACTIVATION_STATE_WAKE_UP,
            physicsClientId=cid,
        )
        pybullet.resetBaseVelocity(b, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)
        self.frozen[i] = False
