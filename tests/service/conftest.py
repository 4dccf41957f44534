"""Shared fixtures of the service tests: app factory, clients, synthetic images."""

from __future__ import annotations

import io
import struct
import warnings
import zlib
from collections.abc import Callable, Iterator
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image, ImageDraw

from planner.synthetic import hex_pile

# Starlette's TestClient warns that it wants httpx2; the installed httpx works.
warnings.filterwarnings("ignore", message=".*httpx2.*")

from starlette.testclient import TestClient  # noqa: E402

from service.app import create_app  # noqa: E402
from service.settings import ServiceSettings  # noqa: E402

# The default cell's gate walls (x = 0.20, opening 0.15 m): workspace.py's numbers.
GATE_WALLS = [[[0.2, 0.075], [0.2, 0.28]], [[0.2, -0.28], [0.2, -0.075]]]


def service_settings(**overrides: object) -> ServiceSettings:
    """Settings for tests: no solver warm-up, no evaluation engine unless asked."""
    # Generous solver deadlines: a cold MPC solve takes ~0.7 s and the machine is shared;
    # the deadline tests set their own.
    base: dict[str, object] = {
        "warm_up": False,
        "evaluations": False,
        "workers": 2,
        "mpc_deadline_s": 10.0,
        "solve_deadline_s": 30.0,
    }
    base.update(overrides)
    return ServiceSettings(**base)  # type: ignore[arg-type]


@pytest.fixture
def make_client() -> Iterator[Callable[..., TestClient]]:
    """Factory: ``make_client(**settings)`` -> a started TestClient (closed at teardown)."""
    clients: list[TestClient] = []

    def make(**overrides: object) -> TestClient:
        client = TestClient(
            create_app(service_settings(**overrides)), raise_server_exceptions=False
        )
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for c in clients:
        c.__exit__(None, None, None)


@pytest.fixture
def client(make_client: Callable[..., TestClient]) -> TestClient:
    return make_client()


def pile(n: int = 140, radius: float = 0.0065, seed: int = 0) -> np.ndarray:
    """A compact hexagonal pile of ``n`` touching particles (metres), centred near the origin."""
    rng = np.random.default_rng(seed)
    return hex_pile(n, radius) + rng.normal(scale=1e-5, size=(n, 2)) - [0.05, 0.0]


PLAN_GATE = [0.2, 0.0]


def plan_body(centre: list[float], n: int = 140, **extra: object) -> dict:
    """A ``/v1/plan`` request body: a pile of ``n`` particles centred at ``centre`` (metres,
    table frame), the gate at ``PLAN_GATE`` between ``GATE_WALLS``, plus ``extra`` fields."""
    pts = pile(n, 0.0065) - pile(n, 0.0065).mean(axis=0) + centre
    return {
        "particles": pts.tolist(),
        "particle_radius": 0.0065,
        "gate": PLAN_GATE,
        "walls": GATE_WALLS,
        **extra,
    }


def disc_image(
    centres_px: np.ndarray, radius_px: float, size: tuple[int, int] = (480, 640)
) -> np.ndarray:
    """Saturated-colour discs on a grey table (the spec's default segmentation)."""
    img = Image.new("RGB", (size[1], size[0]), (128, 128, 128))
    draw = ImageDraw.Draw(img)
    colours = [(220, 30, 30), (30, 200, 40), (30, 60, 220), (230, 200, 20)]
    for k, (u, v) in enumerate(centres_px):
        draw.ellipse(
            [u - radius_px, v - radius_px, u + radius_px, v + radius_px], fill=colours[k % 4]
        )
    return np.asarray(img)


def encode(image: np.ndarray, fmt: str = "PNG") -> bytes:
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, fmt)
    return buf.getvalue()


def png_bomb(width: int = 20000, height: int = 20000) -> bytes:
    """A small valid-header PNG declaring ``width`` x ``height`` grey pixels (a few KB)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    comp = zlib.compressobj(9)
    row = b"\x00" * (width + 1)
    idat = b"".join(comp.compress(row) for _ in range(64)) + comp.flush()
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def problem_of(response) -> dict:  # noqa: ANN001 - httpx.Response
    """Assert an RFC 9457 problem answer and return its body."""
    assert response.headers["content-type"].startswith("application/problem+json"), response.text
    body = response.json()
    assert body["status"] == response.status_code
    assert {"type", "title", "detail"} <= body.keys()
    assert "Traceback" not in response.text
    return body


@pytest.fixture
def h() -> SimpleNamespace:
    """The helpers above, for the test modules (importlib mode cannot import conftest)."""
    return SimpleNamespace(
        pile=pile,
        plan_body=plan_body,
        PLAN_GATE=PLAN_GATE,
        disc_image=disc_image,
        encode=encode,
        png_bomb=png_bomb,
        problem_of=problem_of,
        settings=service_settings,
        GATE_WALLS=GATE_WALLS,
    )
