"""``/docs`` and ``/redoc`` work offline: every asset they load is served by the service."""

from __future__ import annotations

import re
from html.parser import HTMLParser

import pytest


class _Refs(HTMLParser):
    """Every ``src``/``href`` of the page, and the spec URL Swagger UI or ReDoc loads."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in ("src", "href", "spec-url") and value:
                self.urls.append(value)


def _references(html: str) -> list[str]:
    parser = _Refs()
    parser.feed(html)
    # Swagger UI's inline script names the document as ``url: '/openapi.json'``
    return parser.urls + re.findall(r"\burl:\s*'([^']*)'", html)


@pytest.mark.parametrize(("page", "assets"), [("/docs", 3), ("/redoc", 2)])
def test_doc_pages_reference_only_local_urls_that_answer(client, page, assets):
    r = client.get(page)
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/html")
    urls = _references(r.text)
    # the stylesheet/script/favicon plus the OpenAPI document; nothing off this server
    assert len(urls) == assets + 1, urls
    assert "://" not in r.text and "//" not in "".join(u[:2] for u in urls), urls
    for url in urls:
        assert url.startswith("/"), url
        got = client.get(url)
        assert got.status_code == 200, url
        assert len(got.content) > 100, url


def test_swagger_bundle_is_the_real_library(client):
    js = client.get("/docs-assets/swagger-ui-bundle.js")
    assert js.headers["content-type"].startswith(("text/javascript", "application/javascript"))
    assert b"SwaggerUIBundle" in js.content
    assert len(js.content) > 500_000  # the full bundle, not a stub
    redoc = client.get("/docs-assets/redoc.standalone.js")
    assert b"Redoc" in redoc.content


def test_doc_pages_are_not_in_the_api_schema(client):
    paths = client.get("/openapi.json").json()["paths"]
    assert not any(p.startswith(("/docs", "/redoc")) for p in paths)
