"""The planning client against a mock transport, and validation of hostile plan answers."""

from __future__ import annotations

import copy
import json

import httpx
import numpy as np
import pytest

from clients.config import parse_config
from clients.errors import NothingToPlan, ServiceFault
from clients.planning import PlanningClient, parse_plan

GOOD = {
    "action": "herd",
    "cohesion": {"density": 0.5, "regularity": 0.9, "cohesiveness": 0.45},
    "candidates": [[[0.0, 0.0], [0.2, 0.0]]],
    "selected": 0,
    "refined": {
        "states": [[-0.1, 0.0, 0.0], [-0.05, 0.0, 0.0], [0.0, 0.0, 0.0]],
        "controls": [[0.1, 0.0], [0.1, 0.0]],
        "status": "optimal",
        "min_clearance": 0.05,
    },
}


def client(example_dict, handler, **service):
    d = copy.deepcopy(example_dict)
    d["service"].update({"url": "http://planner.test"}, **service)
    cfg = parse_config(d)
    http = httpx.Client(base_url=cfg.service.url, transport=httpx.MockTransport(handler))
    return PlanningClient(cfg.service, cfg.workspace, "k3y", http=http)


def test_image_request_carries_geometry_homography_and_key(example_dict):
    seen = {}

    def handler(req: httpx.Request) -> httpx.Response:
        seen["auth"] = req.headers.get("authorization")
        seen["ctype"] = req.headers["content-type"]
        seen["body"] = req.read()
        return httpx.Response(200, json=GOOD)

    c = client(example_dict, handler)
    img = np.zeros((48, 64, 3), np.uint8)
    plan = c.plan_image(img, np.eye(3))
    assert plan.action == "herd" and plan.states.shape == (3, 3)
    assert seen["auth"] == "Bearer k3y"
    assert seen["ctype"].startswith("multipart/form-data")
    body = seen["body"]
    assert b'name="image"' in body and b"\x89PNG" in body
    assert b'name="H_table_pixel"' in body and b'name="gate"' in body
    assert b"[0.2, 0.0]" in body  # the default workspace's gate (table x max 0.20)


def test_particles_request_is_json(example_dict):
    seen = {}

    def handler(req):
        seen.update(json.loads(req.read()))
        return httpx.Response(200, json=GOOD)

    client(example_dict, handler).plan_particles(np.array([[0, 0], [0.01, 0], [0, 0.01]]), 0.0065)
    assert seen["particle_radius"] == 0.0065 and len(seen["particles"]) == 3
    assert len(seen["walls"]) == 2 and seen["horizon"] == 50


@pytest.mark.parametrize(
    "response,exc,match",
    [
        (httpx.Response(503, json={"detail": "overloaded"}), ServiceFault, "503: overloaded"),
        (httpx.Response(500, text="boom"), ServiceFault, "500"),
        (httpx.Response(401, json={"detail": "bad key"}), ServiceFault, "401"),
        (
            httpx.Response(
                422, json={"type": "urn:sheepdog:problem:no-particles-found", "detail": "empty"}
            ),
            NothingToPlan,
            "empty",
        ),
        (httpx.Response(200, text="not json"), ServiceFault, "non-JSON"),
        (httpx.Response(200, json={"action": "herd"}), ServiceFault, "malformed"),
    ],
)
def test_service_errors_become_faults(example_dict, response, exc, match):
    c = client(example_dict, lambda req: response)
    with pytest.raises(exc, match=match):
        c.plan_image(np.zeros((32, 32, 3), np.uint8), np.eye(3))


def test_unreachable_and_timeout(example_dict):
    def refuse(req):
        raise httpx.ConnectError("connection refused")

    def slow(req):
        raise httpx.ReadTimeout("timed out")

    with pytest.raises(ServiceFault, match="unreachable"):
        client(example_dict, refuse).plan_image(np.zeros((32, 32, 3), np.uint8), np.eye(3))
    with pytest.raises(ServiceFault, match="timed out"):
        client(example_dict, slow).plan_image(np.zeros((32, 32, 3), np.uint8), np.eye(3))


def test_real_socket_unreachable(example_dict):
    d = copy.deepcopy(example_dict)
    d["service"].update(url="http://127.0.0.1:9", timeout_s=0.5)  # discard port: closed
    cfg = parse_config(d)
    c = PlanningClient(cfg.service, cfg.workspace)
    with pytest.raises(ServiceFault):
        c.plan_particles(np.zeros((3, 2)), 0.006)
    c.close()


def _mut(path, value):
    body = copy.deepcopy(GOOD)
    d = body
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    return body


@pytest.mark.parametrize(
    "body,match",
    [
        (_mut(["action"], "dance"), "action"),
        (_mut(["refined", "states"], [[0, 0, 0]]), "n >= 2"),
        (_mut(["refined", "states"], [[0, 0], [1, 1]]), "n >= 2"),
        (_mut(["refined", "states"], [[0, 0, 0], [float("nan"), 0, 0]]), "NaN"),
        (_mut(["refined", "status"], "infeasible"), "not accepted"),
        (_mut(["refined", "status"], "timeout"), "not accepted"),
        (_mut(["refined", "min_clearance"], -0.01), "collides"),
        (_mut(["refined", "states"], "abc"), "malformed"),
        (_mut(["cohesion"], None), "malformed"),
    ],
)
def test_invalid_plans_are_rejected(body, match):
    with pytest.raises(ServiceFault, match=match):
        parse_plan(body, ("optimal",))


def test_timeout_status_can_be_accepted():
    plan = parse_plan(_mut(["refined", "status"], "timeout"), ("optimal", "timeout"))
    assert plan.status == "timeout"
    assert (
        parse_plan(_mut(["refined", "min_clearance"], None), ("optimal",)).min_clearance_m is None
    )
