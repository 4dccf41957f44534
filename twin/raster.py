"""A z-buffered rasteriser of the cell's primitives: the twin's fast top-down renderer.

Every body in the PyBullet client is drawn from its visual shapes
(``getVisualShapeData``: geometry type, dimensions, local visual frame, RGBA) at its pose
(``getBasePositionAndOrientation`` for the base, whose frame is the centre of mass, and
``getLinkStates`` for the links' URDF frames), with the camera's own K and pose:

- spheres (the candies) are ray-traced per pixel, all at once in numpy: the exact
  silhouette and depth of a sphere under the pinhole camera, shaded per pixel;
- boxes and cylinders (table, gate walls, box, racks, T-tools, UR3 links; a cylinder as a
  16-sided prism, a capsule as a cylinder and two spheres) are convex polyhedra: each face
  that looks at the camera is filled with OpenCV and depth-tested against a float z-buffer,
  flat-shaded;
- bodies whose base and links all have zero mass are the static cell: drawn once into a
  cached colour and depth layer that is reused while their shapes and poses stay the same.

Shading (as PyBullet's TinyRenderer does it, coefficients fitted to its frames here):
colour x (ambient 0.6 + diffuse 0.35 max(0, n.l) + specular 0.05 max(0, r.v)^8) with the
light direction ``[0.2, 0.1, 1.0]`` (table frame, toward the light), no shadows. Pixel
(u, v) samples the ray through the spec's pixel centre (u, v), so a particle centre
projects to the same pixel as with TinyRenderer and ``TopDownCamera.project``.

Choice (issue 19), CPU time per 640x480 frame measured on the shared 2-core machine
(``benchmarks/bench_twin.py``, medians of 7, alternating on the same scene):

| scene | TinyRenderer | PyBullet EGL (Mesa llvmpipe) | this rasteriser |
|---|---|---|---|
| 140 candies | 80-87 ms | 18-25 ms (wall) | 5.0-5.7 ms (15-17x) |
| 500 candies | 94-102 ms | 56 ms (wall) | 13 ms (7x) |
| 140 candies, arms mode (two UR3 in view) | 88-100 ms | - | 12-14 ms (7x) |
| 1000 candies | 114 ms | - | 21 ms |

The EGL plugin works headless here on Mesa's software EGL, but misses the 15 ms target
(3-4x TinyRenderer, mostly the read-back into Python lists) and needs Debian's Mesa EGL
packages in CI; rejected. This rasteriser needs nothing but numpy and OpenCV. Against
TinyRenderer (``tests/twin/test_camera_raster.py``): the same particle pixels (mask IoU
>= 0.9), detected centres within 0.6 px of the projection in both, the same perception
count; cylinders are flat-shaded facets where TinyRenderer interpolates normals, so grey
shapes differ by a few grey levels. Meshes and planes are not drawn (``UnsupportedShape``):
the cell has none.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import pybullet

from twin.errors import UnsupportedShape

CYLINDER_SIDES = 16
SPHERE_CHUNK = 128
_CUBE = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
BACKGROUND_RGB = (178, 178, 204)
"""Colour where no shape is hit (the cell's 2 m floor covers the whole view)."""


@dataclass(frozen=True)
class Lighting:
    """Directional light, table frame; coefficients multiply the shape's colour."""

    direction: tuple[float, float, float] = (0.2, 0.1, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.35
    specular: float = 0.05
    shininess: float = 8.0


@dataclass(frozen=True)
class _Prim:
    """One visual shape in the world: kind, pose (R (3, 3), t (3,)), dimensions, RGB 0..1."""

    kind: int
    R: np.ndarray
    t: np.ndarray
    dims: tuple[float, ...]
    rgb: np.ndarray


def _quat_matrix(q: Any) -> np.ndarray:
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


class SceneRaster:
    """Renders a PyBullet client's bodies through one ``TopDownCamera``.

    Args:
        camera: the camera (its ``spec`` K, ``position`` and ``R_cam_table``).
        lighting: the light.
    """

    def __init__(self, camera: Any, lighting: Lighting | None = None) -> None:
        s = camera.spec
        self.width, self.height = s.width, s.height
        self.fx, self.fy, self.cx, self.cy = s.fx, s.fy, s.cx, s.cy
        self.near = s.near_m
        self.R = np.asarray(camera.R_cam_table, float)
        self.pos = np.asarray(camera.position, float)
        self.light = lighting or Lighting()
        ld = np.asarray(self.light.direction, float)
        self.l_cam = (self.R @ (ld / np.linalg.norm(ld))).astype(np.float32)
        self.dx = ((np.arange(self.width) - self.cx) / self.fx).astype(np.float64)
        self.dy = ((np.arange(self.height) - self.cy) / self.fy).astype(np.float64)
        self.dx32, self.dy32 = self.dx.astype(np.float32), self.dy.astype(np.float32)
        self._static_key: bytes | None = None
        self._static: tuple[np.ndarray, np.ndarray] | None = None

    # -- scene ----------------------------------------------------------------------------
    def _collect(self, cid: int):
        """(static prims, dynamic prims, sphere centres (n, 3), radii (n,), RGB (n, 3))."""
        static: list[_Prim] = []
        dynamic: list[_Prim] = []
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
            frames = self._link_frames(cid, body)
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
                    out.append(_Prim(pybullet.GEOM_CYLINDER, Rv, tv, (length, radius), rgb))
                    for sign in (-1, 1):
                        centres.append(tv + sign * Rv[:, 2] * length / 2)
                        radii.append(radius)
                        colours.append(rgb)
                elif kind in (pybullet.GEOM_BOX, pybullet.GEOM_CYLINDER):
                    out.append(_Prim(kind, Rv, tv, tuple(sh[3]), rgb))
                else:
                    raise UnsupportedShape(
                        f"body {body} link {sh[1]} has visual geometry type {kind}; the raster "
                        "renderer draws spheres, boxes, cylinders and capsules (use "
                        "renderer='tiny')"
                    )
        return (
            static,
            dynamic,
            np.asarray(centres, float).reshape(-1, 3),
            np.asarray(radii, float),
            np.asarray(colours, float).reshape(-1, 3),
        )

    @staticmethod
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

    # -- drawing --------------------------------------------------------------------------
    def render(self, client: Any) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of the client's current state.

        Args:
            client: a ``BulletClient`` or a physics client id.
        """
        cid = int(getattr(client, "_client", client))
        static, dynamic, centres, radii, colours = self._collect(cid)
        key = _key(static)
        if key != self._static_key or self._static is None:
            colour = np.empty((self.height, self.width, 3), np.uint8)
            colour[:] = BACKGROUND_RGB
            depth = np.full((self.height, self.width), np.inf, np.float32)
            for prim in static:
                self._draw_polyhedron(colour, depth, prim)
            self._static, self._static_key = (colour, depth), key
        colour, depth = (a.copy() for a in self._static)
        for prim in dynamic:
            self._draw_polyhedron(colour, depth, prim)
        if len(centres):
            self._draw_spheres(colour, depth, centres, radii, colours)
        return colour

    def _shade(self, n_cam: np.ndarray, view: np.ndarray) -> float:
        """Lighting factor of a unit normal (3,) seen along the unit ray ``view`` (3,)."""
        ndl = float(n_cam @ self.l_cam)
        return float(
            self._factor(np.array([ndl]), np.array([2 * ndl * (n_cam @ view) - self.l_cam @ view]))[
                0
            ]
        )

    def _factor(self, ndl: np.ndarray, rv: np.ndarray) -> np.ndarray:
        """ambient + diffuse max(0, n.l) + specular max(0, -r.v)^shininess, r the reflected
        light direction (2 (n.l) n - l) and v the unit ray from the camera."""
        L = self.light
        spec = np.maximum(0.0, -rv) ** L.shininess
        return L.ambient + L.diffuse * np.maximum(0.0, ndl) + L.specular * spec

    def _draw_polyhedron(self, colour: np.ndarray, depth: np.ndarray, prim: _Prim) -> None:
        verts, faces, normals = _polyhedron(prim)
        vc = (verts - self.pos) @ self.R.T  # camera frame (x right, y down, z forward)
        in_front = vc[:, 2] > self.near
        with np.errstate(divide="ignore", invalid="ignore"):
            uv_all = np.column_stack(
                [self.fx * vc[:, 0] / vc[:, 2] + self.cx, self.fy * vc[:, 1] / vc[:, 2] + self.cy]
            )
        if in_front.all():
            (umin, vmin), (umax, vmax) = uv_all.min(axis=0), uv_all.max(axis=0)
            if umax < -1 or umin > self.width or vmax < -1 or vmin > self.height:
                return  # wholly outside the view (a parked tool)
        nc = normals @ self.R.T
        first = vc[[f[0] for f in faces]]
        facing = np.einsum("ij,ij->i", nc, first) < 0  # back faces look away from the camera
        for i in np.flatnonzero(facing):
            face, n = faces[i], nc[i]
            if not in_front[face].all():
                continue  # not clipped: the cell has nothing this close to the camera
            pts, uv = vc[face], uv_all[face]
            u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int), 0)
            u1 = min(int(np.ceil(uv[:, 0].max())) + 1, self.width)
            v1 = min(int(np.ceil(uv[:, 1].max())) + 1, self.height)
            if u0 >= u1 or v0 >= v1:
                continue
            mask = np.zeros((v1 - v0, u1 - u0), np.uint8)
            fixed = np.round((uv - (u0, v0)) * 256).astype(np.int32)
            cv2.fillConvexPoly(mask, fixed, 1, lineType=cv2.LINE_8, shift=8)
            vv, uu = np.nonzero(mask)
            if not len(vv):
                continue
            vv += v0
            uu += u0
            nd = n[0] * self.dx[uu] + n[1] * self.dy[vv] + n[2]
            with np.errstate(divide="ignore", invalid="ignore"):
                z = float(n @ pts[0]) / nd
            win = (z > 0) & (z < depth[vv, uu])
            if not win.any():
                continue
            vv, uu = vv[win], uu[win]
            centre = pts.mean(axis=0)
            factor = self._shade(n, centre / np.linalg.norm(centre))
            depth[vv, uu] = z[win]
            colour[vv, uu] = _to_u8(prim.rgb * factor)

    def _draw_spheres(
        self,
        colour: np.ndarray,
        depth: np.ndarray,
        centres: np.ndarray,
        radii: np.ndarray,
        rgb: np.ndarray,
    ) -> None:
        C = (centres - self.pos) @ self.R.T
        ok = C[:, 2] - radii > self.near
        C, radii, rgb = C[ok], radii[ok], rgb[ok]
        for i in range(0, len(C), SPHERE_CHUNK):  # chunks keep the temporaries in cache
            part = slice(i, i + SPHERE_CHUNK)
            self._draw_sphere_chunk(colour, depth, C[part], radii[part], rgb[part])

    def _draw_sphere_chunk(
        self,
        colour: np.ndarray,
        depth: np.ndarray,
        C: np.ndarray,
        radii: np.ndarray,
        rgb: np.ndarray,
    ) -> None:
        uf = self.fx * C[:, 0] / C[:, 2] + self.cx
        vf = self.fy * C[:, 1] / C[:, 2] + self.cy
        uc, vc = np.round(uf).astype(np.int32), np.round(vf).astype(np.int32)
        # the projection of a sphere lies inside that of its bounding cube's corners
        corners = C[:, None, :] + radii[:, None, None] * _CUBE[None]
        cu = self.fx * corners[..., 0] / corners[..., 2] + self.cx
        cv = self.fy * corners[..., 1] / corners[..., 2] + self.cy
        reach = max(np.abs(cu - uc[:, None]).max(), np.abs(cv - vc[:, None]).max())
        half = int(np.ceil(reach))
        off = np.arange(-half, half + 1, dtype=np.int32)
        pu = uc[:, None, None] + off[None, None, :]
        pv = vc[:, None, None] + off[None, :, None]
        inside = (pu >= 0) & (pu < self.width) & (pv >= 0) & (pv < self.height)
        dx = self.dx32[np.clip(pu, 0, self.width - 1)]
        dy = self.dy32[np.clip(pv, 0, self.height - 1)]
        C32 = C.astype(np.float32)
        a = dx * dx + dy * dy + np.float32(1.0)
        b = dx * C32[:, 0, None, None] + dy * C32[:, 1, None, None] + C32[:, 2, None, None]
        # squared distance of the sphere centre from the ray, |C x d|^2 / |d|^2 (no
        # cancellation, unlike b^2 - a c), against r^2
        c0, c1, c2 = (C32[:, i, None, None] for i in range(3))
        cross2 = (c1 - c2 * dy) ** 2 + (c2 * dx - c0) ** 2 + (c0 * dy - c1 * dx) ** 2
        disc = a * (radii.astype(np.float32)[:, None, None] ** 2) - cross2  # = b^2 - a c
        hit = inside & (disc >= 0)
        k, iv, iu = np.nonzero(hit)
        a_h, b_h, root = a[hit], b[hit], np.sqrt(disc[hit])
        t = (b_h - root) / a_h  # camera-frame depth of the near intersection (ray z = 1)
        u, v = pu[k, 0, iu], pv[k, iv, 0]
        pix = v * self.width + u
        flat = depth.reshape(-1)  # a view: the z-buffer test of every hit at once
        np.minimum.at(flat, pix, t)
        win = t <= flat[pix]  # the nearest surface at its pixel (exact ties: either)
        k, u, v, t, pix = k[win], u[win], v[win], t[win], pix[win]
        a_h, root = a_h[win], root[win]
        # shading from scalars: n = (t d - C) / r, so n.l = (t d.l - C.l) / r and, with the
        # unit view ray d / |d|, n.v = -sqrt(disc) / (r |d|) and l.v = d.l / |d|
        lx, ly, lz = (float(x) for x in self.l_cam)
        rr = radii.astype(np.float32)[k]
        d_l = self.dx32[u] * lx + self.dy32[v] * ly + lz
        ndl = (t * d_l - C32[k] @ self.l_cam) / rr
        norm_d = np.sqrt(a_h)
        ndv = -root / (rr * norm_d)
        factor = self._factor(ndl, 2 * ndl * ndv - d_l / norm_d)
        out = (rgb[k].astype(np.float32) * (255 * factor)[:, None] + 0.5).astype(np.uint8)
        colour.reshape(-1, 3)[pix] = out


def _to_u8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(rgb * 255 + 0.5, 0, 255).astype(np.uint8)


def _key(prims: list[_Prim]) -> bytes:
    parts = [np.array([p.kind, *p.dims], float).tobytes() for p in prims]
    parts += [np.concatenate([p.R.ravel(), p.t, p.rgb]).tobytes() for p in prims]
    return b"".join(parts)


def _polyhedron(prim: _Prim) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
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
