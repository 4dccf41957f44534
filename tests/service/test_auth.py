"""Bearer auth when a key is set; loopback-only bind without a key."""

from __future__ import annotations

import pytest
from pydantic import SecretStr

from service.settings import ServiceSettings, is_loopback_host

BODY = {"contour": [[0, 0], [1, 0], [1, 1], [0, 1]], "occupied_area": 0.5}


def test_default_bind_is_loopback():
    s = ServiceSettings(warm_up=False, evaluations=False)
    assert s.host == "127.0.0.1"
    s.check_bind()


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.10", "::", "example.com"])
def test_non_loopback_bind_needs_a_key(host):
    with pytest.raises(ValueError, match="API key"):
        ServiceSettings(host=host).check_bind()
    ServiceSettings(host=host, api_key=SecretStr("k")).check_bind()


@pytest.mark.parametrize(
    "host,loop",
    [
        ("127.0.0.1", True),
        ("127.8.0.1", True),
        ("::1", True),
        ("[::1]", True),
        ("localhost", True),
        ("10.0.0.1", False),
    ],
)
def test_loopback_detection(host, loop):
    assert is_loopback_host(host) is loop


def test_bearer_token_required_when_key_set(make_client, h):
    client = make_client(api_key=SecretStr("s3cret"))
    r = client.post("/v1/cohesion", json=BODY)
    assert r.status_code == 401
    assert r.headers["www-authenticate"].startswith("Bearer")
    h.problem_of(r)
    r = client.post("/v1/cohesion", json=BODY, headers={"Authorization": "Bearer wrong"})
    assert r.status_code == 401
    r = client.post("/v1/cohesion", json=BODY, headers={"Authorization": "Basic czNjcmV0"})
    assert r.status_code == 401
    r = client.post("/v1/cohesion", json=BODY, headers={"Authorization": "Bearer s3cret"})
    assert r.status_code == 200
    assert client.get("/metrics").status_code == 401
    # liveness and readiness stay open for probes
    assert client.get("/healthz").status_code == 200
    assert client.get("/readyz").status_code == 200
    doc = client.get("/openapi.json").json()
    assert "HTTPBearer" in doc["components"]["securitySchemes"]


def test_no_key_means_no_auth_and_no_scheme(client):
    assert client.post("/v1/cohesion", json=BODY).status_code == 200
    assert "securitySchemes" not in client.get("/openapi.json").json().get("components", {})


def test_empty_key_counts_as_unset():
    assert ServiceSettings(api_key=SecretStr("")).api_key is None
