"""Bad input answers 4xx problem+json, never 5xx, never a traceback."""

from __future__ import annotations

import pytest

SQUARE = [[0, 0], [1, 0], [1, 1], [0, 1]]


@pytest.mark.parametrize(
    "body",
    [
        '{"contour": [[0, 0], [1, 0], [1, 1], [0, NaN]], "occupied_area": 0.5}',
        '{"contour": [[0, 0], [1, 0], [1, 1], [0, 1]], "occupied_area": Infinity}',
        '{"contour": [[0, 0], [1, 0], [1, 1], [0, 1]], "occupied_area": -Infinity}',
    ],
)
def test_nan_and_infinity_are_422(client, h, body):
    r = client.post("/v1/cohesion", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422
    p = h.problem_of(r)
    assert p["errors"][0]["type"] == "finite_number"


def test_nan_in_analyze_json_is_422(client, h):
    body = '{"particles": [[0, 0], [0.01, 0], [NaN, 0.01]], "particle_radius": 0.005}'
    r = client.post("/v1/analyze", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422
    h.problem_of(r)


@pytest.mark.parametrize("value", ["false", "true", '"0.5"', "null", "[0.5]"])
def test_floats_are_strict(client, h, value):
    body = '{"contour": [[0, 0], [1, 0], [1, 1], [0, 1]], "occupied_area": ' + value + "}"
    r = client.post("/v1/cohesion", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    h.problem_of(r)


def test_bool_coordinate_is_not_a_number(client, h):
    r = client.post(
        "/v1/cohesion", json={"contour": [[0, 0], [1, False], [1, 1]], "occupied_area": 0}
    )
    assert r.status_code == 422
    h.problem_of(r)


def test_integers_are_accepted_as_floats(client):
    r = client.post("/v1/cohesion", json={"contour": SQUARE, "occupied_area": 0})
    assert r.status_code == 200


@pytest.mark.parametrize("path", ["/v1/cohesion", "/v1/analyze", "/v1/refine", "/v1/plan"])
@pytest.mark.parametrize("body", ['{"contour": [[0,', "{", "nope", '{"a": 1,}'])
def test_malformed_json_is_400(client, h, path, body):
    r = client.post(path, content=body, headers={"content-type": "application/json"})
    assert r.status_code == 400, r.text
    h.problem_of(r)


HOSTILE_JSON = {
    "deep": "[" * 100_000 + "]" * 100_000,
    "long-int": '{"particles": [[1' + "0" * 5000 + ', 0]], "particle_radius": 0.01}',
    "not-utf8": b'{"particles": "\xff"}',
}


@pytest.mark.parametrize("path", ["/v1/cohesion", "/v1/analyze", "/v1/analyze:batch", "/v1/plan"])
@pytest.mark.parametrize("kind", sorted(HOSTILE_JSON))
def test_hostile_json_is_400(client, h, path, kind):
    body = HOSTILE_JSON[kind]
    body = body if isinstance(body, bytes) else body.encode()
    r = client.post(path, content=body, headers={"content-type": "application/json"})
    assert r.status_code == 400, r.text
    h.problem_of(r)


@pytest.mark.parametrize("path", ["/v1/analyze", "/v1/plan"])
def test_overflowing_float_is_422(client, h, path):
    body = '{"particles": [[1e400, 0], [0, 0], [1, 1]], "particle_radius": 0.01, "gate": [0, 0]}'
    r = client.post(path, content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422
    h.problem_of(r)


@pytest.mark.parametrize("path", ["/v1/analyze", "/v1/plan"])
def test_empty_json_body_is_400(client, h, path):
    r = client.post(path, content=b"", headers={"content-type": "application/json"})
    assert r.status_code == 400
    h.problem_of(r)


@pytest.mark.parametrize("path", ["/v1/analyze", "/v1/plan"])
def test_unsupported_media_type_is_415(client, h, path):
    r = client.post(path, content=b"particles", headers={"content-type": "text/plain"})
    assert r.status_code == 415
    h.problem_of(r)


def test_unknown_field_is_422(client, h):
    r = client.post("/v1/cohesion", json={"contour": SQUARE, "occupied_area": 0, "extra": 1})
    assert r.status_code == 422
    assert h.problem_of(r)["errors"][0]["loc"][-1] == "extra"


@pytest.mark.parametrize(
    "path,body",
    [
        ("/v1/analyze", {"particles": [], "particle_radius": 0.01}),
        ("/v1/analyze", {"particles": [[0, 0]] * 2001, "particle_radius": 0.01}),
        ("/v1/analyze", {"particles": [[0, 0]] * 3, "particle_radius": 0}),
        ("/v1/analyze", {"particles": [[0, 0]] * 3, "particle_radius": 0.01, "harmonics": 0}),
        ("/v1/analyze", {"particles": [[0, 0]] * 3, "particle_radius": 0.01, "harmonics": 33}),
        ("/v1/analyze", {"particles": [[0, 0]] * 3, "particle_radius": 0.01, "samples": 2}),
        ("/v1/analyze", {"particles": [[0, 0, 0]] * 3, "particle_radius": 0.01}),
        ("/v1/analyze", {"particles": [[1e300, 0]] * 3, "particle_radius": 0.01}),
        ("/v1/refine", {"waypoints": [[0, 0]] * 257, "start": [0, 0, 0]}),
        ("/v1/refine", {"waypoints": [[0, 0], [1, 1]], "start": [0, 0, 0], "horizon": 201}),
        ("/v1/refine", {"waypoints": [[0, 0], [1, 1]], "start": [0, 0, 0], "horizon": 2.5}),
        ("/v1/refine", {"waypoints": [[0, 0], [1, 1]], "start": [0, 0]}),
        ("/v1/refine", {"waypoints": [[0, 0], [1, 1]], "start": [0, 0, 0], "clearance": -1}),
        ("/v1/cohesion", {"contour": [[0, 0], [1, 1]], "occupied_area": 0}),
        ("/v1/cohesion", {"contour": SQUARE, "occupied_area": -1}),
        ("/v1/analyze:batch", {"scenes": []}),
    ],
)
def test_caps_and_ranges_are_422(client, h, path, body):
    r = client.post(path, json=body)
    assert r.status_code == 422, r.text
    h.problem_of(r)


def test_degenerate_contour_is_422_from_the_planner(client, h):
    r = client.post("/v1/cohesion", json={"contour": [[0, 0], [1, 0], [2, 0]], "occupied_area": 0})
    assert r.status_code == 422
    assert "degenerate" in h.problem_of(r)["type"]


def test_unknown_route_and_method_are_problems(client, h):
    r = client.get("/v2/nothing")
    assert r.status_code == 404
    h.problem_of(r)
    r = client.get("/v1/cohesion")
    assert r.status_code == 405
    assert r.headers["allow"] == "POST"
    h.problem_of(r)
    r = client.post("/v1/evaluations/abc")
    assert r.status_code == 405
    assert r.headers["allow"] == "DELETE, GET"


def test_internal_error_is_a_bare_500_problem(make_client, h):
    client = make_client()

    def boom() -> None:
        raise RuntimeError("secret internal detail")

    from service.deps import get_settings

    client.app.dependency_overrides[get_settings] = boom
    r = client.post("/v1/refine", json={"waypoints": [[0, 0], [1, 1]], "start": [0, 0, 0]})
    assert r.status_code == 500
    p = h.problem_of(r)
    assert "secret" not in r.text and "RuntimeError" not in r.text
    assert p["detail"]
