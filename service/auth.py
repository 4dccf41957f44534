"""Bearer-token authentication (only when an API key is configured)."""

from __future__ import annotations

import hmac

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from service.errors import UnauthorizedError

_bearer = HTTPBearer(auto_error=False, description="the service's API key")


def require_api_key(
    request: Request, credentials: HTTPAuthorizationCredentials | None = Depends(_bearer)
) -> None:
    """FastAPI dependency: the request must carry ``Authorization: Bearer <api_key>``.

    Installed on the protected routers only when ``settings.api_key`` is set, so the OpenAPI
    document declares the bearer scheme exactly when it is enforced.

    Raises:
        UnauthorizedError: no bearer token, or a different one (constant-time comparison).
    """
    key = request.app.state.settings.api_key
    if key is None:
        return
    challenge = {"WWW-Authenticate": 'Bearer realm="sheepdog"'}
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise UnauthorizedError("this route needs 'Authorization: Bearer <key>'", headers=challenge)
    if not hmac.compare_digest(
        credentials.credentials.encode("utf-8"), key.get_secret_value().encode("utf-8")
    ):
        raise UnauthorizedError("the bearer token is not valid", headers=challenge)
