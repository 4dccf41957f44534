"""`sheepdog serve [--host 127.0.0.1] [--port 8000]`: the HTTP planning service (uvicorn).

Other settings come from ``SHEEPDOG_*`` environment variables (see
``service.settings.ServiceSettings``); a non-loopback ``--host`` needs ``SHEEPDOG_API_KEY``.
"""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the HTTP planning service")
    p.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="TCP port (default 8000)")
    p.add_argument("--workers", type=int, default=None, help="planning worker threads")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from sheepdog.commands import CommandError

    try:
        import uvicorn  # noqa: F401 - checked before the service package
        from pydantic import ValidationError

        from service.app import create_app
        from service.settings import ServiceSettings
    except ImportError as exc:
        raise CommandError(
            f"the service extra is not installed ({exc}); pip install 'sheepdog[service]'"
        ) from None
    overrides = {
        k: v
        for k, v in (("host", args.host), ("port", args.port), ("workers", args.workers))
        if v is not None
    }
    try:
        settings = ServiceSettings(**overrides)  # type: ignore[arg-type]
        settings.check_bind()
    except ValidationError as exc:
        raise CommandError(
            f"bad service setting: {exc.errors()[0]['msg']} "
            f"({'.'.join(map(str, exc.errors()[0]['loc']))})"
        ) from None
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    # The serving process is ours: let worker threads hand the GIL to the event loop sooner.
    sys.setswitchinterval(settings.gil_switch_interval_s)
    if settings.opencv_threads:
        import cv2  # after service's import: OPENCV_IO_MAX_IMAGE_PIXELS is already set

        cv2.setNumThreads(settings.opencv_threads)
    uvicorn.run(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level="info",
        access_log=False,
    )
    return 0
