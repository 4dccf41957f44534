"""The visual shapes of a PyBullet scene, read for the raster renderer (``twin.raster``).

``read_scene`` walks every body of a physics client: ``getVisualShapeData`` gives each shape's
geometry type, dimensions, local visual frame (relative to the link's URDF frame) and RGBA;
the base's URDF frame is its centre-of-mass frame (``getBasePositionAndOrientation``) composed
with the inverse of its local inertial frame (``getDynamicsInfo``), the links' come from
``getLinkStates`` (``worldLinkFramePosition``/``Orientation``). Spheres (the candies, and a
capsule's ends) are returned as centres, radii and colours; boxes, cylinders and capsules'
shafts as ``Primitive`` values, split into static bodies (every link massless: table, gate,
box, racks) and the rest. Meshes and planes raise ``UnsupportedShape``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet

from twin.errors import UnsupportedShape

CYLINDER_SIDES = 16
"""A cylinder is drawn as a prism with this many side faces."""


@dataclass(frozen=True)
class Primitive:
    """One box or cylinder in the world: PyBullet geometry type, pose (R (3, 3), t (3,), table
    frame), dimensions (box: full extents; cylinder: length, radius; metres), RGB 0..1."""

    kind: int
    R: np.ndarray
    t: np.ndarray
    dims: tuple[float, ...]
    rgb: np.ndarray


@dataclass(frozen=True)
class VisualScene:
    """What ``read_scene`` found: static and moving primitives, and the spheres.

    Attributes:
        static: primitives of bodies whose every link is massless (fixed cell parts).
        dynamic: the other primitives (tools, arm links).
        centres: (n, 3) sphere centres, table frame, metres; ``radii`` (n,) metres;
            ``colours`` (n, 3) RGB 0..1.
    """

    static: list[Primitive]
    dynamic: list[Primitive]
    centres: np.ndarray
    radii: np.ndarray
    colours: np.ndarray


def _quat_matrix(q: Any) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w); identity when it is degenerate."""
    x, y, z, w = (float(v) for v in q)
    n = x * x + y * y + z * z + w * w
    if not np.isfinite(n) or n < 1e-12:
        return np.eye(3)
    s = 2.0 / n
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


def read_scene(cid: int) -> VisualScene:
    """Every body's visual shapes in physics client ``cid``, posed in the table frame."""
    static: list[Primitive] = []
    dynamic: list[Primitive] = []
    centres: list[Any] = []
    radii: list[float] = []
    colours: list[Any] = []
    for i in range(pybullet.getNumBodies(physicsClientId=cid)):
        body = pybullet.getBodyUniqueId(i, physicsClientId=cid)
        shapes = pybullet.getVisualShapeData(body, physicsClientId=cid)
        if not shapes:
            continue
        first = shapes[0]
        lone_sphere = len(shapes) == 1 and first[2] == pybullet.GEOM_SPHERE
        if (
            lone_sphere
            and first[1] == -1
            and not any(first[5])
            and not any(pybullet.getDynamicsInfo(body, -1, physicsClientId=cid)[3])
        ):  # a sphere centred on its base frame and its centre of mass: the candies
            pos = pybullet.getBasePositionAndOrientation(body, physicsClientId=cid)[0]
            centres.append(pos)
            radii.append(first[3][0])
            colours.append(first[7][:3])
            continue
        frames = _link_frames(cid, body)
        is_static = all(
            pybullet.getDynamicsInfo(body, link, physicsClientId=cid)[0] == 0 for link in frames
        )
        out = static if is_static else dynamic
        for sh in shapes:
            Rl, tl = frames[sh[1]]
            Rv = Rl @ _quat_matrix(sh[6])
            tv = Rl @ np.asarray(sh[5], float) + tl
            rgb = np.asarray(sh[7][:3], float)
            kind = sh[2]
            if kind == pybullet.GEOM_SPHERE:
                centres.append(tv)
                radii.append(sh[3][0])
                colours.append(rgb)
            elif kind == pybullet.GEOM_CAPSULE:
                length, radius = sh[3][0], sh[3][1]
                out.append(Primitive(pybullet.GEOM_CYLINDER, Rv, tv, (length, radius), rgb))
                for sign in (-1, 1):
                    centres.append(tv + sign * Rv[:, 2] * length / 2)
                    radii.append(radius)
                    colours.append(rgb)
            elif kind in (pybullet.GEOM_BOX, pybullet.GEOM_CYLINDER):
                out.append(Primitive(kind, Rv, tv, tuple(sh[3]), rgb))
            else:
                raise UnsupportedShape(
                    f"body {body} link {sh[1]} has visual geometry type {kind}; the raster "
                    "renderer draws spheres, boxes, cylinders and capsules (use "
                    "renderer='tiny')"
                )
    return VisualScene(
        static,
        dynamic,
        np.asarray(centres, float).reshape(-1, 3),
        np.asarray(radii, float),
        np.asarray(colours, float).reshape(-1, 3),
    )


def _link_frames(cid: int, body: int) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """World (R, t) of each link's URDF frame; -1 is the base."""
    pos, orn = pybullet.getBasePositionAndOrientation(body, physicsClientId=cid)
    info = pybullet.getDynamicsInfo(body, -1, physicsClientId=cid)
    R_com = _quat_matrix(orn)
    R_in = _quat_matrix(info[4])
    R_base = R_com @ R_in.T
    t_base = np.asarray(pos, float) - R_base @ np.asarray(info[3], float)
    frames = {-1: (R_base, t_base)}
    n = pybullet.getNumJoints(body, physicsClientId=cid)
    if n:
        states = pybullet.getLinkStates(body, list(range(n)), physicsClientId=cid)
        for j, st in enumerate(states):
            frames[j] = (_quat_matrix(st[5]), np.asarray(st[4], float))
    return frames


def static_key(prims: list[Primitive]) -> bytes:
    """Bytes that change whenever a primitive's kind, size, pose or colour does."""
    parts = [np.array([p.kind, *p.dims], float).tobytes() for p in prims]
    parts += [np.concatenate([p.R.ravel(), p.t, p.rgb]).tobytes() for p in prims]
    return b"".join(parts)


def polyhedron(prim: Primitive) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """World vertices (m, 3), faces (vertex index arrays) and outward unit normals (f, 3)."""
    local, faces, nl = _local_polyhedron(prim.kind, prim.dims)
    return local @ prim.R.T + prim.t, faces, nl @ prim.R.T


@functools.lru_cache(maxsize=256)
def _local_polyhedron(
    kind: int, dims: tuple[float, ...]
) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """Vertices, faces and normals of a box or cylinder in its own frame (cached: read-only)."""
    if kind == pybullet.GEOM_BOX:
        h = np.asarray(dims[:3], float) / 2
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        local = signs * h
        faces = [
            np.array([0, 1, 3, 2]),  # -x
            np.array([4, 5, 7, 6]),  # +x
            np.array([0, 1, 5, 4]),  # -y
            np.array([2, 3, 7, 6]),  # +y
            np.array([0, 2, 6, 4]),  # -z
            np.array([1, 3, 7, 5]),  # +z
        ]
        nl = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1.0]])
    else:  # cylinder along local z: dims (length, radius)
        length, radius = dims[0], dims[1]
        m = CYLINDER_SIDES
        ang = 2 * np.pi * np.arange(m) / m
        ring = np.column_stack([radius * np.cos(ang), radius * np.sin(ang)])
        local = np.vstack(
            [
                np.column_stack([ring, np.full(m, -length / 2)]),
                np.column_stack([ring, np.full(m, length / 2)]),
            ]
        )
        idx = np.arange(m)
        nxt = (idx + 1) % m
        faces = [np.array([i, j, m + j, m + i]) for i, j in zip(idx, nxt, strict=True)]
        faces += [idx[::-1].copy(), m + idx]
        mid = ang + np.pi / m
        nl = np.vstack(
            [np.column_stack([np.cos(mid), np.sin(mid), np.zeros(m)]), [[0, 0, -1.0], [0, 0, 1.0]]]
        )
    return local, faces, nl
