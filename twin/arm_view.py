# mypy: disable-error-code="attr-defined"
# (a mixin: the state its methods read is set in ArmRig (twin.arms)'s __init__)
"""What the top-down camera cannot see because of an arm: the known shapes of its links (and
of the tool it holds) projected from the camera's optical centre onto the table plane, and
the segmentation-render count of hidden work-area pixels the tests check that against. A
table point is hidden when the ray from it to the camera meets a shape, that is when the
shape's central projection onto the table plane covers it.
"""

from __future__ import annotations

import numpy as np
import pybullet

from twin.arm_kinematics import JOINTS, TRANSIT_Z_M, joint_move
from twin.visual_scene import _link_frames, _quat_matrix

VIEW_MARGIN_M = 0.01
"""A shape's projection within this of the work area counts as hiding it (``hides_view``)."""
SIDE_OUT_M = 0.035
"""How far beyond the table's side edge the tool waits between strokes (out of the view)."""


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


class ArmViewing:
    """The camera-view methods of ``ArmRig`` (a mixin, moved from ``twin.arms``): whether an
    arm hides part of the work area, and moving the arms out of the view."""

    def clear_view(self) -> bool:
        """Move every arm that may hide part of the table or the box (``hides_view``) out
        of the view (``park``; an arm without its tool straight to its park joints), so the
        next image hides nothing; whether any arm moved. After every action the arms are
        already out of the view, so this normally moves nothing."""
        moved = False
        for arm in self.robots:
            if not self.hides_view(arm, self.q[arm]):
                continue
            moved = True
            if self.holding[arm]:
                self.park(arm)
            else:
                self._play(arm, joint_move(self.q[arm], self.park_q[arm], self._dt), free=True)
        return moved

    def side_pose(self, arm: str) -> np.ndarray:
        """The tool pose (4,) out of the view nearest the tool: at transit height,
        ``SIDE_OUT_M`` beyond the table's side edge on the arm's own side, the crossbar
        turned along that edge (heading +-pi/2, the one nearer the tool's)."""
        x, _, _, yaw = self._tips(arm, self.q[arm][None])[0]  # where the flange holds it
        sign = 1.0 if self.layout.mount(arm).base_xyz[1] > 0 else -1.0
        edge = self._area[3] if sign > 0 else -self._area[2]
        heading = min((np.pi / 2, -np.pi / 2), key=lambda h: abs(np.angle(np.exp(1j * (h - yaw)))))
        x = float(np.clip(x, *self._side_x))
        return np.array([x, sign * (edge + SIDE_OUT_M), TRANSIT_Z_M, heading])

    def hides_view(self, arm: str, q: np.ndarray) -> bool:
        """Whether ``arm`` at joints q, with its tool if it holds it, may hide part of the
        table or the box from the camera. The URDF's visual shapes of the arm's links (at q)
        and of the tool (where the flange holds it) are sampled on their surfaces (every
        ~5 mm along, 24 points around) and projected from the camera's optical centre onto
        the table plane; any point within 1 cm of the work area (table and box) counts.
        Nothing in the simulation changes (the joints are put back)."""
        rid, cid = self.robots[arm], self._c._client
        self._reset_joints(rid, JOINTS, [[v] for v in np.asarray(q, float).tolist()])
        try:
            frames = _link_frames(cid, rid)
        finally:
            self._reset_joints(rid, JOINTS, [[v] for v in self.q[arm].tolist()])
        if arm not in self._shapes:
            self._shapes[arm] = (
                pybullet.getVisualShapeData(rid, physicsClientId=cid),
                pybullet.getVisualShapeData(self._world.tools[arm], physicsClientId=cid),
            )
        pts = [surface_points(sh, *frames[sh[1]]) for sh in self._shapes[arm][0]]
        if self.holding[arm]:
            tip = self._tips(arm, np.asarray(q, float)[None])[0]
            c, s_ = np.cos(tip[3]), np.sin(tip[3])
            R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
            pts += [surface_points(sh, R, tip[:3]) for sh in self._shapes[arm][1]]
        return shades_area(np.vstack(pts), self._eye, self._area, VIEW_MARGIN_M)
