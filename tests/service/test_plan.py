"""``POST /v1/plan``: action choice, candidates that end at the gate, a wall-safe refinement."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from shapely.geometry import LineString, Point


@pytest.fixture(scope="module")
def plan_client():
    from starlette.testclient import TestClient

    from service.app import create_app
    from service.settings import ServiceSettings

    settings = ServiceSettings(  # with solver warm-up; generous deadlines on a shared machine
        evaluations=False, workers=2, mpc_deadline_s=10.0, solve_deadline_s=30.0
    )
    app = create_app(settings)
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def test_far_pile_is_herded_near_compact_pile_is_pushed(plan_client, h):
    body = h.plan_body([-0.15, 0.05])
    pts = np.asarray(body["particles"])
    r = plan_client.post("/v1/plan", json=body)
    assert r.status_code == 200, r.text
    d = r.json()
    assert np.linalg.norm(pts.mean(axis=0) - h.PLAN_GATE) > 0.3
    assert d["action"] == "herd"
    body = h.plan_body([0.09, 0.0], n=60)
    pts = np.asarray(body["particles"])
    r = plan_client.post("/v1/plan", json=body)
    assert r.status_code == 200, r.text
    d = r.json()
    assert np.linalg.norm(pts.mean(axis=0) - h.PLAN_GATE) < 0.15  # the rules' near_gate_m
    assert d["cohesion"]["cohesiveness"] > 0.5  # a hexagonal pile is compact
    assert d["action"] == "push"


def test_candidates_end_at_the_gate_and_refinement_clears_walls(plan_client, h):
    body = h.plan_body([-0.1, -0.05], farthest_points=4, horizon=40)
    r = plan_client.post("/v1/plan", json=body)
    assert r.status_code == 200, r.text
    d = r.json()
    assert 1 <= len(d["candidates"]) <= 4
    assert 0 <= d["selected"] < len(d["candidates"])
    for cand in d["candidates"]:
        np.testing.assert_allclose(cand[-1], h.PLAN_GATE, atol=1e-9)
    ref = d["refined"]
    assert ref["status"] == "optimal"
    assert len(ref["states"]) == 41 and len(ref["controls"]) == 40
    walls = [LineString(w) for w in h.GATE_WALLS]
    clearance = min(w.distance(Point(s[:2])) for s in ref["states"] for w in walls)
    assert clearance > 0.0
    assert ref["min_clearance"] <= clearance + 1e-6


def test_start_pose_is_respected(plan_client, h):
    body = h.plan_body([-0.15, 0.0], start=[-0.3, 0.1, 0.0])
    d = plan_client.post("/v1/plan", json=body).json()
    np.testing.assert_allclose(d["refined"]["states"][0], [-0.3, 0.1, 0.0], atol=1e-6)


def test_plan_from_an_image_needs_a_homography(plan_client, h):
    r_px = 9.0
    centres = h.pile(40, r_px) + [300.05, 240]
    png = h.encode(h.disc_image(centres, r_px))
    form = {"gate": "[0.2, 0.0]", "walls": str(h.GATE_WALLS)}
    files = {"image": ("s.png", png, "image/png")}
    r = plan_client.post("/v1/plan", files=files, data=form)
    assert r.status_code == 422
    assert "homography" in h.problem_of(r)["detail"]
    H = [[0.001, 0.0, -0.4], [0.0, -0.001, 0.24], [0.0, 0.0, 1.0]]  # 1 mm / px
    r = plan_client.post("/v1/plan", files=files, data={**form, "H_table_pixel": str(H)})
    assert r.status_code == 200, r.text
    assert r.json()["action"] in ("herd", "push")


def test_plan_bad_requests(plan_client, h):
    body = h.plan_body([-0.1, 0.0])
    for bad in (
        {**body, "gate": [0.2]},
        {**body, "walls": [[[0, 0], [0, 0], [1, 1]]]},
        {**body, "horizon": 1000},
        {**body, "farthest_points": 0},
        {**body, "tool_length": -0.1},
        {**body, "start": [0, 0, "NaN"]},
    ):
        text = json.dumps(bad).replace('"NaN"', "NaN")
        r = plan_client.post("/v1/plan", content=text, headers={"content-type": "application/json"})
        assert r.status_code == 422, r.text
        h.problem_of(r)
    no_gate = {k: v for k, v in body.items() if k != "gate"}
    assert plan_client.post("/v1/plan", json=no_gate).status_code == 422


def test_motion_past_the_deadline_reports_timeout(make_client, h, monkeypatch):
    from service.routes import plan as plan_route

    real = plan_route._motion_job

    def slow(*args):
        time.sleep(3.0)
        return real(*args)

    monkeypatch.setattr(plan_route, "_motion_job", slow)
    client = make_client(solve_deadline_s=1.5)
    body = h.plan_body([-0.1, 0.0], n=30)
    r = client.post("/v1/plan", json=body)
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["refined"]["status"] == "timeout"
    assert d["candidates"] == [] and d["selected"] is None
    assert d["action"] in ("herd", "push")


# Schemathesis's body: three particles at one point, the gate among them, one 88 km wall.
FUZZED_PLAN = {
    "farthest_points": 5,
    "gate": [0.0, 0.0],
    "harmonics": 5,
    "horizon": 50,
    "particle_radius": 1e-05,
    "particles": [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
    "planner": "rules",
    "samples": 64,
    "start": None,
    "tool_length": None,
    "walls": [
        [
            [-87987.6992361137, 2.5890419884777833e-42],
            [2.5189852063298393e-175, -1.1653754856425306e-07],
        ]
    ],
}


def test_plan_after_a_request_with_many_far_walls_is_not_a_server_error(make_client):
    """A request naming 64 walls kilometres away answered within its deadline (a timeout
    refinement) but kept the only worker building a 64-slot MPC for ~46 s, so the next
    request's scene job waited in the queue and answered 503. Walls no trajectory can reach
    get no slot in the NLP now; both answers are 200 (or a documented 4xx), never 5xx."""
    client = make_client(workers=1, solve_deadline_s=5.0, mpc_deadline_s=2.0)
    far = [[[1000.0 + i, 500.0], [1000.0 + i, 501.0]] for i in range(63)]
    first = dict(FUZZED_PLAN, walls=FUZZED_PLAN["walls"] + far)
    for body in (first, FUZZED_PLAN):
        r = client.post("/v1/plan", json=body)
        assert r.status_code in (200, 422), r.text
        if r.status_code == 200:
            assert r.json()["action"] in ("herd", "push")


def test_an_image_reaches_the_loops_scene(plan_client, h):
    """One route from an image to a Scene (``planner.camera_scene.perceive_image``): the
    service plans on the scene the loop perceives, particles in the box left out."""
    from planner.camera_scene import perceive_image
    from service.schemas import RequestCell

    r_px = 9.0
    pile = h.pile(40, r_px) + [300.05, 240]  # on the table: table (-0.1, 0.0) at 1 mm / px
    in_box = np.array([[620.0, 200.0], [620.0, 260.0]])  # table (0.22, +-0.03): in the box
    png = h.encode(h.disc_image(np.vstack([pile, in_box]), r_px))
    H = [[0.001, 0.0, -0.4], [0.0, -0.001, 0.24], [0.0, 0.0, 1.0]]
    form = {"gate": "[0.2, 0.0]", "walls": str(h.GATE_WALLS), "H_table_pixel": str(H)}
    r = plan_client.post("/v1/plan", files={"image": ("s.png", png, "image/png")}, data=form)
    assert r.status_code == 200, r.text
    seen = perceive_image(
        h.disc_image(np.vstack([pile, in_box]), r_px),
        np.array(H),
        RequestCell(
            gate_point=(0.2, 0.0), wall_segments=tuple(tuple(map(tuple, w)) for w in h.GATE_WALLS)
        ),
        known_radius=False,
    )
    # independent of the code: the 40 discs drawn on the table, at the homography's positions
    table = np.column_stack([pile[:, 0] * 0.001 - 0.4, 0.24 - pile[:, 1] * 0.001])
    assert seen.centres.shape == (40, 2)
    d = np.linalg.norm(seen.centres[:, None] - table[None], axis=2).min(axis=1)
    assert d.max() < 0.0015
    assert seen.scene is not None and len(seen.scene.groups) == 1
    assert seen.scene.particle_radius == pytest.approx(0.009, rel=0.15)
    got = r.json()["cohesion"]
    want = seen.scene.groups[0].cohesion
    assert got["cohesiveness"] == pytest.approx(want.cohesiveness, abs=1e-9)
    assert got["density"] == pytest.approx(want.density, abs=1e-9)
