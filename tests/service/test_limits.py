"""Request-body size limit: 413 for declared and for chunked bodies."""

from __future__ import annotations

import json

LIMIT = 4096


def _cohesion_body(n: int) -> bytes:
    pts = [[float(i % 7), float(i // 7)] for i in range(n)]
    return json.dumps({"contour": pts, "occupied_area": 0.1}).encode()


def test_declared_length_over_limit_is_413(make_client, h):
    client = make_client(max_body_bytes=LIMIT)
    body = _cohesion_body(600)
    assert len(body) > LIMIT
    r = client.post("/v1/cohesion", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert "at most 4096 bytes" in h.problem_of(r)["detail"]


def test_chunked_body_over_limit_is_413(make_client, h):
    client = make_client(max_body_bytes=LIMIT)
    body = _cohesion_body(600)

    def chunks():
        for i in range(0, len(body), 1000):
            yield body[i : i + 1000]

    r = client.post("/v1/cohesion", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413
    h.problem_of(r)


def test_chunked_multipart_over_limit_is_413(make_client, h):
    client = make_client(max_body_bytes=LIMIT)
    boundary = "xyz"
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="image"; filename="a.png"\r\n'
        "Content-Type: image/png\r\n\r\n"
    ).encode()

    def chunks():
        yield head
        for _ in range(10):
            yield b"\x00" * 1000

    r = client.post(
        "/v1/analyze",
        content=chunks(),
        headers={"content-type": f"multipart/form-data; boundary={boundary}"},
    )
    assert r.status_code == 413
    h.problem_of(r)


def test_body_under_limit_passes(make_client):
    client = make_client(max_body_bytes=LIMIT)
    body = _cohesion_body(40)
    assert len(body) < LIMIT
    r = client.post("/v1/cohesion", content=body, headers={"content-type": "application/json"})
    assert r.status_code in (200, 422)  # the shape may be degenerate; never 413


def test_bad_content_length_is_400(make_client, h):
    client = make_client(max_body_bytes=LIMIT)
    r = client.post(
        "/v1/cohesion",
        content=b"{}",
        headers={"content-type": "application/json", "content-length": "-5"},
    )
    assert r.status_code == 400
