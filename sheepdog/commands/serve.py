"""`sheepdog serve [--host 127.0.0.1] [--port 8000]`: the HTTP planning service (uvicorn).

Other settings come from ``SHEEPDOG_*`` environment variables (see
``service.settings.ServiceSettings``); a non-loopback ``--host`` needs ``SHEEPDOG_API_KEY``.
``--llm-url`` / ``--vlm-url`` (or ``SHEEPDOG_LLM_URL`` / ``SHEEPDOG_VLM_URL``) name the models
``/v1/plan`` may use; their keys come from ``SHEEPDOG_LLM_API_KEY`` / ``SHEEPDOG_VLM_API_KEY``.
"""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the HTTP planning service")
    p.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="TCP port (default 8000)")
    p.add_argument("--workers", type=int, default=None, help="planning worker threads")
    p.add_argument("--llm-url", default=None, help="LLM base URL for planner=llm requests")
    p.add_argument("--llm-model", default=None, help="LLM model name")
    p.add_argument("--vlm-url", default=None, help="VLM base URL (start choice on images)")
    p.add_argument("--vlm-model", default=None, help="VLM model name")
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
        for k, v in (
            ("host", args.host),
            ("port", args.port),
            ("workers", args.workers),
            ("llm_url", args.llm_url),
            ("llm_model", args.llm_model),
            ("vlm_url", args.vlm_url),
            ("vlm_model", args.vlm_model),
        )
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
