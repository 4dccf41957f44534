"""What the top-down camera cannot see because of an arm: the known shapes of its links (and
of the tool it holds) projected from the camera's optical centre onto the table plane, and
the segmentation-render count of hidden work-area pixels the tests check that against. A
table point is hidden when the ray from it to the camera meets a shape, that is when the
shape's central projection onto the table plane covers it.
"""

from __future__ import annotations

import numpy as np
import pybullet

from twin.visual_scene import _quat_matrix


def shades_area(
    points: np.ndarray, eye: np.ndarray, area: tuple[float, float, float, float], margin_m: float
) -> bool:
    """Whether any of the points (k, 3) (table frame, metres), projected from the camera's
    optical centre ``eye`` (3,) onto the table plane, falls within ``margin_m`` of the
    rectangle ``area`` = (x0, x1, y0, y1); points not below ``eye`` are not seen."""
    P = np.asarray(points, dtype=float)
    H = float(eye[2])
    P = P[P[:, 2] < H - 1e-3]
    rel = P - eye
    xy = eye[:2] + rel[:, :2] * (H / -rel[:, 2])[:, None]
    x0, x1, y0, y1 = area
    m = margin_m
    inside = (xy[:, 0] > x0 - m) & (xy[:, 0] < x1 + m) & (xy[:, 1] > y0 - m) & (xy[:, 1] < y1 + m)
    return bool(np.any(inside))


def surface_points(shape: tuple, R_link: np.ndarray, t_link: np.ndarray) -> np.ndarray:
    """Points (k, 3) on the surface of one visual shape (``getVisualShapeData`` row: box,
    cylinder, capsule or sphere), its link's URDF frame at (R_link, t_link), table frame."""
    kind, dims = shape[2], shape[3]
    R = R_link @ _quat_matrix(shape[6])
    t = R_link @ np.asarray(shape[5], float) + t_link
    ring = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    if kind in (pybullet.GEOM_CYLINDER, pybullet.GEOM_CAPSULE):
        length, radius = float(dims[0]), float(dims[1])
        half = length / 2 + (radius if kind == pybullet.GEOM_CAPSULE else 0.0)
        z = np.linspace(-half, half, max(2, int(np.ceil(2 * half / 0.005)) + 1))
        local = np.stack(
            np.broadcast_arrays(
                radius * np.cos(ring)[None], radius * np.sin(ring)[None], z[:, None]
            ),
            axis=-1,
        ).reshape(-1, 3)
    elif kind == pybullet.GEOM_SPHERE:
        r = float(dims[0])
        el = np.linspace(-np.pi / 2, np.pi / 2, 13)[:, None]
        local = np.stack(
            np.broadcast_arrays(
                r * np.cos(el) * np.cos(ring), r * np.cos(el) * np.sin(ring), r * np.sin(el)
            ),
            axis=-1,
        ).reshape(-1, 3)
    else:  # a box: a grid on each face
        h = np.asarray(dims[:3], float) / 2
        g = [np.linspace(-v, v, max(2, int(np.ceil(2 * v / 0.005)) + 1)) for v in h]
        X, Y, Z = np.meshgrid(*g, indexing="ij")
        grid = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
        local = grid[np.any(np.isclose(np.abs(grid), h), axis=1)]
    return local @ R.T + t


def arm_pixels_over_work_area(client, camera, robots: dict[str, int], ws) -> int:
    """Pixels of the camera image where an arm's link (or base) hides the table or the box
    (a segmentation render; the tools are not counted: they are meant to be seen)."""
    spec = camera.spec
    _, _, _, _, seg = client.getCameraImage(
        spec.width,
        spec.height,
        viewMatrix=camera.view_matrix(),
        projectionMatrix=camera.projection_matrix(),
        shadow=0,
        renderer=client.ER_TINY_RENDERER,
    )
    seg = np.asarray(seg, dtype=np.int64).reshape(spec.height, spec.width)
    body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
    arm_px = np.isin(body, list(robots.values()))
    if not arm_px.any():
        return 0
    v, u = np.nonzero(arm_px)
    H = camera.H_surface_pixel
    xyw = np.column_stack([u, v, np.ones(len(u))]) @ H.T
    xy = xyw[:, :2] / xyw[:, 2:3]
    over = (
        (xy[:, 0] >= ws.table_x[0])
        & (xy[:, 0] <= ws.box_x[1])
        & (xy[:, 1] >= ws.table_y[0])
        & (xy[:, 1] <= ws.table_y[1])
    )
    return int(np.sum(over))
