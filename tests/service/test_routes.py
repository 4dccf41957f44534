"""Every route's happy path, checked against numbers computed outside the service."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

SQUARE8 = [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1], [0.5, 1], [0, 1], [0, 0.5]]


def test_healthz_readyz(client):
    assert client.get("/healthz").json() == {"status": "ok"}
    r = client.get("/readyz")
    assert r.status_code == 200
    assert r.json()["status"] == "ready"


def test_readyz_is_503_before_start(h):
    from starlette.testclient import TestClient

    from service.app import create_app

    c = TestClient(create_app(h.settings()))  # not entered: no lifespan, no pool
    r = c.get("/readyz")
    assert r.status_code == 503
    assert r.json()["checks"]["worker_pool"] == "not running"
    r = c.post("/v1/refine", json={"waypoints": [[0, 0], [1, 0]], "start": [0, 0, 0]})
    assert r.status_code == 503
    h.problem_of(r)


def test_metrics_prometheus_text(client):
    client.get("/healthz")
    client.post("/v1/cohesion", json={"contour": SQUARE8, "occupied_area": 0.5})
    r = client.get("/metrics")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/plain; version=0.0.4")
    text = r.text
    assert 'sheepdog_http_requests_total{method="GET",route="/healthz",status="200"} 1' in text
    assert 'route="/v1/cohesion",status="200"} 1' in text
    assert "# TYPE sheepdog_http_request_duration_seconds histogram" in text
    assert 'le="+Inf"' in text
    for line in text.splitlines():
        if line and not line.startswith("#"):
            name_labels, value = line.rsplit(" ", 1)
            float(value)


def test_cohesion_matches_the_spec_table(client):
    # Spec: eight points "corners + edge midpoints" of a square give regularity 0.935;
    # at density 0.5 cohesiveness 0.467 (Table I).
    r = client.post("/v1/cohesion", json={"contour": SQUARE8, "occupied_area": 0.5})
    assert r.status_code == 200
    c = r.json()
    assert c["density"] == pytest.approx(0.5)
    assert c["regularity"] == pytest.approx(0.935, abs=1e-3)
    assert c["cohesiveness"] == pytest.approx(0.467, abs=1e-3)
    rect = [[0, 0], [4, 0], [8, 0], [8, 1], [8, 2], [4, 2], [0, 2], [0, 1]]
    c = client.post("/v1/cohesion", json={"contour": rect, "occupied_area": 8.0}).json()
    assert c["regularity"] == pytest.approx(0.681, abs=1e-3)
    assert c["cohesiveness"] == pytest.approx(0.341, abs=1e-3)


def test_analyze_particles(client, h):
    pts = h.pile(60, 0.0065)
    far = h.pile(5, 0.0065, seed=3) + [0.2, 0.15]
    body = {"particles": np.vstack([pts, far]).tolist(), "particle_radius": 0.0065}
    r = client.post("/v1/analyze", json={**body, "harmonics": 7, "samples": 48})
    assert r.status_code == 200, r.text
    d = r.json()
    assert [g["particle_count"] for g in d["groups"]] == [60, 5]
    assert d["main_group"] == 0 and d["frame"] == "table"
    g = d["groups"][0]
    assert g["fourier"]["harmonics"] == 7
    assert len(g["fourier"]["coefficients"]) == 15
    assert g["occupied_area"] == pytest.approx(60 * math.pi * 0.0065**2, rel=1e-6)
    poly = Polygon(g["contour"])
    assert poly.exterior.is_ccw
    # the outline contains every particle disc of the group (independent geometry)
    hull = poly.buffer(1e-4)
    assert all(hull.contains(Point(p)) for p in pts)
    np.testing.assert_allclose(g["centroid"], pts.mean(axis=0), atol=0.01)
    assert 0 <= g["cohesion"]["cohesiveness"] <= 1


def test_analyze_image_pixels_and_table_frame(client, h):
    r_px = 9.0
    a = h.pile(19, r_px) + [200.05, 240]
    b = h.pile(7, r_px, seed=1) + [450.05, 200]
    png = h.encode(h.disc_image(np.vstack([a, b]), r_px))
    r = client.post("/v1/analyze", files={"image": ("scene.png", png, "image/png")})
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["frame"] == "pixel"
    assert [g["particle_count"] for g in d["groups"]] == [19, 7]
    np.testing.assert_allclose(d["groups"][0]["centroid"], a.mean(axis=0), atol=2.0)

    # a homography: 1 mm per pixel, v flipped (table y to the left of the image top)
    H = [[0.001, 0.0, -0.32], [0.0, -0.001, 0.24], [0.0, 0.0, 1.0]]
    r = client.post(
        "/v1/analyze",
        files={"image": ("scene.png", png, "image/png")},
        data={"H_table_pixel": str(H), "harmonics": "4"},
    )
    assert r.status_code == 200, r.text
    t = r.json()
    assert t["frame"] == "table"
    c_px = np.array(d["groups"][0]["centroid"])
    expected = np.array([0.001 * c_px[0] - 0.32, -0.001 * c_px[1] + 0.24])
    np.testing.assert_allclose(t["groups"][0]["centroid"], expected, atol=5e-4)
    assert t["groups"][0]["fourier"]["harmonics"] == 4
    assert Polygon(t["groups"][0]["contour"]).exterior.is_ccw


def test_configured_homography_applies_to_images(make_client, h):
    H = ((0.001, 0.0, 0.0), (0.0, 0.001, 0.0), (0.0, 0.0, 1.0))
    client = make_client(H_table_pixel=H)
    a = h.pile(19, 9.0) + [200.05, 240]
    png = h.encode(h.disc_image(a, 9.0))
    r = client.post("/v1/analyze", files={"image": ("s.png", png, "image/png")})
    assert r.status_code == 200
    assert r.json()["frame"] == "table"
    np.testing.assert_allclose(r.json()["groups"][0]["centroid"], a.mean(0) * 0.001, atol=2e-3)


def test_image_without_particles_is_422(client, h):
    blank = h.encode(np.full((120, 160, 3), 128, dtype=np.uint8))
    r = client.post("/v1/analyze", files={"image": ("b.png", blank, "image/png")})
    assert r.status_code == 422
    h.problem_of(r)


def assert_same_analysis(got: dict, single: dict) -> None:
    """Same fields in the same order, same groups; numbers equal up to float rounding (the
    batch sums and transforms in a different order than the single-scene path)."""
    assert list(got) == list(single)
    assert {k: v for k, v in got.items() if k != "groups"} == {
        k: v for k, v in single.items() if k != "groups"
    }
    assert len(got["groups"]) == len(single["groups"])
    for a, b in zip(got["groups"], single["groups"], strict=True):
        assert list(a) == list(b)
        assert a["particle_count"] == b["particle_count"]
        assert a["fourier"]["harmonics"] == b["fourier"]["harmonics"]
        for key in ("contour", "centroid", "area", "occupied_area"):
            np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(
            a["fourier"]["coefficients"], b["fourier"]["coefficients"], rtol=0, atol=1e-12
        )
        assert list(a["cohesion"]) == list(b["cohesion"])
        for key, value in b["cohesion"].items():
            assert a["cohesion"][key] == pytest.approx(value, rel=1e-9, abs=1e-12)


def test_analyze_batch_equals_single_requests(client, h):
    scenes = [
        {"particles": h.pile(30, 0.0065, seed=s).tolist(), "particle_radius": 0.0065}
        for s in range(3)
    ]
    scenes[2]["harmonics"] = 3
    r = client.post("/v1/analyze:batch", json={"scenes": scenes, "harmonics": 6})
    assert r.status_code == 200, r.text
    results = r.json()["results"]
    assert len(results) == 3
    for scene, got in zip(scenes, results, strict=True):
        single = client.post("/v1/analyze", json={"harmonics": 6, **scene}).json()
        assert_same_analysis(got, single)
    assert results[2]["groups"][0]["fourier"]["harmonics"] == 3


def test_analyze_batch_of_mixed_scenes_equals_single_requests(client, h):
    # different sizes, radii and options, scattered scenes with many groups: the batch is
    # vectorised across scenes (planner.batch) and must still answer what each single does
    rng = np.random.default_rng(11)
    scenes = [
        {"particles": h.pile(140, 0.0065, seed=1).tolist(), "particle_radius": 0.0065},
        {"particles": rng.uniform(-0.1, 0.1, (60, 2)).tolist(), "particle_radius": 0.004},
        {"particles": h.pile(3, 0.02).tolist(), "particle_radius": 0.02, "samples": 16},
        {"particles": (h.pile(40, 0.01, seed=2) + 0.3).tolist(), "particle_radius": 0.01},
    ]
    r = client.post("/v1/analyze:batch", json={"scenes": scenes, "harmonics": 4})
    assert r.status_code == 200, r.text
    results = r.json()["results"]
    assert len(results[1]["groups"]) > 3
    for scene, got in zip(scenes, results, strict=True):
        single = client.post("/v1/analyze", json={"harmonics": 4, **scene}).json()
        assert_same_analysis(got, single)


def test_analyze_batch_with_an_invalid_scene_names_it(client, h):
    # schema-valid, but spread over 1e5 m the raster is coarser than the 10 um radius
    good = {"particles": h.pile(10, 0.0065).tolist(), "particle_radius": 0.0065}
    bad = {"particles": [[0, 0], [1e5, 0], [0, 1e5]], "particle_radius": 1e-5}
    r = client.post("/v1/analyze:batch", json={"scenes": [good, good, bad, good]})
    assert r.status_code == 422, r.text
    body = h.problem_of(r)
    assert body["detail"].startswith("scene 2: ")
    assert body["type"].endswith("invalid-scene")


def _wall_lines(walls):
    return [LineString(w) for w in walls]


def test_refine_keeps_clear_of_walls(client, h):
    body = {
        "waypoints": [[-0.2, 0.0], [0.0, 0.05], [0.15, 0.0]],
        "start": [-0.25, 0.0, 0.0],
        "walls": h.GATE_WALLS,
        "clearance": 0.01,
        "horizon": 30,
    }
    r = client.post("/v1/refine", json=body)
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["status"] == "optimal"
    assert len(d["states"]) == 31 and len(d["controls"]) == 30
    np.testing.assert_allclose(d["states"][0], body["start"], atol=1e-6)
    lines = _wall_lines(h.GATE_WALLS)
    tip_clearance = min(w.distance(Point(s[:2])) for s in d["states"] for w in lines)
    assert tip_clearance >= 0.01 - 1e-4
    assert d["min_clearance"] <= tip_clearance + 1e-6


def test_refine_outer_deadline_gives_timeout_status(make_client, h):
    client = make_client(solve_deadline_s=0.001)
    body = {"waypoints": [[-0.2, 0.0], [0.1, 0.0]], "start": [-0.25, 0.0, 0.0], "horizon": 40}
    r = client.post("/v1/refine", json=body)
    assert r.status_code == 200
    d = r.json()
    assert d["status"] == "timeout"
    assert d["states"] == [] and d["min_clearance"] is None


def test_refine_planner_rejection_is_422(client, h):
    # every waypoint at the start: the refiner refuses (nothing to refine)
    body = {"waypoints": [[0.0, 0.0], [0.0, 0.0]], "start": [0.0, 0.0, 0.0]}
    r = client.post("/v1/refine", json=body)
    assert r.status_code == 422
    h.problem_of(r)


def test_analyze_image_with_a_background_frame(client, h):
    r_px = 9.0
    pts = h.pile(30, r_px) + [300.05, 240]
    image = h.disc_image(pts, r_px)
    empty = h.disc_image(np.zeros((0, 2)), r_px)
    files = {
        "image": ("scene.png", h.encode(image), "image/png"),
        "background": ("empty.png", h.encode(empty), "image/png"),
    }
    r = client.post("/v1/analyze", files=files)
    assert r.status_code == 200, r.text
    assert sum(g["particle_count"] for g in r.json()["groups"]) == 30
    files["background"] = ("small.png", h.encode(empty[:100, :100]), "image/png")
    r = client.post("/v1/analyze", files=files)
    assert r.status_code == 422
    assert "background frame" in r.json()["detail"]
