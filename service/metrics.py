"""Request metrics in the Prometheus text exposition format (version 0.0.4), hand-written.

Counters and a latency histogram per (method, route template, status); the route template
(``/v1/evaluations/{id}``) rather than the raw path keeps the label set bounded.
"""

from __future__ import annotations

import bisect
import threading
import time
from collections import defaultdict
from collections.abc import Callable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: Latency histogram bucket upper bounds, seconds.
BUCKETS_S = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)

PROMETHEUS_MEDIA_TYPE = "text/plain; version=0.0.4; charset=utf-8"


class Metrics:
    """Thread-safe request counters, a latency histogram and named gauges/counters."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._requests: dict[tuple[str, str, str], int] = defaultdict(int)
        self._hist: dict[tuple[str, str], list[int]] = {}
        self._sum: dict[tuple[str, str], float] = defaultdict(float)
        self._counters: dict[str, tuple[str, int]] = {}
        self._gauges: dict[str, tuple[str, Callable[[], float]]] = {}

    def observe(self, method: str, route: str, status: int, seconds: float) -> None:
        """Record one finished request."""
        with self._lock:
            self._requests[(method, route, str(status))] += 1
            key = (method, route)
            counts = self._hist.setdefault(key, [0] * (len(BUCKETS_S) + 1))
            counts[bisect.bisect_left(BUCKETS_S, seconds)] += 1
            self._sum[key] += seconds

    def inc(self, name: str, help_text: str, amount: int = 1) -> None:
        """Add to a named counter (``sheepdog_<name>_total``)."""
        with self._lock:
            _, value = self._counters.get(name, (help_text, 0))
            self._counters[name] = (help_text, value + amount)

    def gauge(self, name: str, help_text: str, read: Callable[[], float]) -> None:
        """Register a gauge read at exposition time."""
        with self._lock:
            self._gauges[name] = (help_text, read)

    def render(self) -> str:
        """The exposition text."""
        lines = [
            "# HELP sheepdog_http_requests_total HTTP requests by method, route and status.",
            "# TYPE sheepdog_http_requests_total counter",
        ]
        with self._lock:
            for (method, route, status), n in sorted(self._requests.items()):
                lines.append(
                    f"sheepdog_http_requests_total{{{_labels(method, route)},"
                    f'status="{status}"}} {n}'
                )
            lines += [
                "# HELP sheepdog_http_request_duration_seconds Request latency.",
                "# TYPE sheepdog_http_request_duration_seconds histogram",
            ]
            for (method, route), counts in sorted(self._hist.items()):
                labels = _labels(method, route)
                cumulative = 0
                for bound, c in zip((*BUCKETS_S, float("inf")), counts, strict=True):
                    cumulative += c
                    le = "+Inf" if bound == float("inf") else repr(bound)
                    lines.append(
                        f'sheepdog_http_request_duration_seconds_bucket{{{labels},le="{le}"}} '
                        f"{cumulative}"
                    )
                lines.append(
                    f"sheepdog_http_request_duration_seconds_sum{{{labels}}} "
                    f"{self._sum[(method, route)]:.6f}"
                )
                lines.append(
                    f"sheepdog_http_request_duration_seconds_count{{{labels}}} {cumulative}"
                )
            for name, (help_text, value) in sorted(self._counters.items()):
                lines += [
                    f"# HELP sheepdog_{name}_total {help_text}",
                    f"# TYPE sheepdog_{name}_total counter",
                    f"sheepdog_{name}_total {value}",
                ]
            gauges = sorted(self._gauges.items())
        for name, (help_text, read) in gauges:
            lines += [
                f"# HELP sheepdog_{name} {help_text}",
                f"# TYPE sheepdog_{name} gauge",
                f"sheepdog_{name} {float(read())}",
            ]
        return "\n".join(lines) + "\n"


def _escape(value: str) -> str:
    return value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")


def _labels(method: str, route: str) -> str:
    return f'method="{_escape(method)}",route="{_escape(route)}"'


class MetricsMiddleware:
    """ASGI middleware timing every HTTP request into a :class:`Metrics`."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = 500

        async def send_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            route = scope.get("route")
            template = getattr(route, "path", None) or "unmatched"
            self.metrics.observe(
                scope.get("method", "?"), template, status, time.perf_counter() - start
            )
