"""``/docs`` (Swagger UI) and ``/redoc`` served from installed files, never from a CDN.

FastAPI's own doc pages load their JavaScript and CSS from a CDN, so on an offline cell
network they are blank. The ``fastapi-offline`` package ships the Swagger UI and ReDoc
bundles (its ``static/`` folder); they are mounted at :data:`ASSETS_PATH` and FastAPI's
``get_swagger_ui_html`` / ``get_redoc_html`` are pointed at them. ReDoc's Google Fonts are
off (another external request).
"""

from __future__ import annotations

import importlib.resources
import logging
from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

logger = logging.getLogger(__name__)

#: Where the bundled doc assets are served.
ASSETS_PATH = "/docs-assets"
#: The files the pages load, all from :data:`ASSETS_PATH`.
SWAGGER_JS, SWAGGER_CSS, REDOC_JS, FAVICON = (
    "swagger-ui-bundle.js",
    "swagger-ui.css",
    "redoc.standalone.js",
    "favicon.png",
)


def assets_dir() -> Path | None:
    """The installed folder holding the doc assets, or None when it is not installed."""
    try:
        root = Path(str(importlib.resources.files("fastapi_offline") / "static"))
    except ModuleNotFoundError:
        return None
    wanted = (SWAGGER_JS, SWAGGER_CSS, REDOC_JS, FAVICON)
    return root if all((root / name).is_file() for name in wanted) else None


def install_docs(app: FastAPI) -> None:
    """Serve ``/docs`` and ``/redoc`` with local assets (create the app with
    ``docs_url=None, redoc_url=None``). Without the assets the pages are left out and a
    warning is logged: better no page than a blank one."""
    root = assets_dir()
    if root is None:
        logger.warning("fastapi-offline is not installed: /docs and /redoc are not served")
        return
    app.mount(ASSETS_PATH, StaticFiles(directory=root), name="docs-assets")
    openapi_url = app.openapi_url or "/openapi.json"
    title = app.title

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=openapi_url,
            title=f"{title} - Swagger UI",
            swagger_js_url=f"{ASSETS_PATH}/{SWAGGER_JS}",
            swagger_css_url=f"{ASSETS_PATH}/{SWAGGER_CSS}",
            swagger_favicon_url=f"{ASSETS_PATH}/{FAVICON}",
        )

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> HTMLResponse:
        return get_redoc_html(
            openapi_url=openapi_url,
            title=f"{title} - ReDoc",
            redoc_js_url=f"{ASSETS_PATH}/{REDOC_JS}",
            redoc_favicon_url=f"{ASSETS_PATH}/{FAVICON}",
            with_google_fonts=False,
        )
