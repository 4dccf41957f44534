"""A z-buffered rasteriser of the cell's primitives: the twin's fast top-down renderer.

Every body in the PyBullet client is drawn from its visual shapes (``twin.visual_scene``:
``getVisualShapeData``: geometry type, dimensions, local visual frame, RGBA) at its pose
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

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from twin.visual_scene import Primitive, polyhedron, read_scene, static_key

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

    # -- drawing --------------------------------------------------------------------------
    def render(self, client: Any) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of the client's current state.

        Args:
            client: a ``BulletClient`` or a physics client id.
        """
        cid = int(getattr(client, "_client", client))
        scene = read_scene(cid)
        static, dynamic = scene.static, scene.dynamic
        centres, radii, colours = scene.centres, scene.radii, scene.colours
        key = static_key(static)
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

    def _draw_polyhedron(self, colour: np.ndarray, depth: np.ndarray, prim: Primitive) -> None:
        verts, faces, normals = polyhedron(prim)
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
