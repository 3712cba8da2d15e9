"""Dependencies of the routes, through ``Annotated``: settings, store, manager, and the
bearer-token check.

The token is compared in constant time (``secrets.compare_digest``) and never echoed.
"""

from __future__ import annotations

import secrets
from concurrent.futures import Executor
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from harness.campaigns.engine import CampaignManager
from harness.campaigns.store import Store
from harness.service.settings import Settings

__all__ = ["AuthDep", "ManagerDep", "ParsePoolDep", "SettingsDep", "StoreDep"]

_bearer = HTTPBearer(auto_error=False, description="the service's API token")


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_manager(request: Request) -> CampaignManager:
    return request.app.state.manager


def get_parse_pool(request: Request) -> Executor:
    return request.app.state.parse_pool


SettingsDep = Annotated[Settings, Depends(get_settings)]
ParsePoolDep = Annotated[Executor, Depends(get_parse_pool)]
StoreDep = Annotated[Store, Depends(get_store)]
ManagerDep = Annotated[CampaignManager, Depends(get_manager)]


def require_token(
    settings: SettingsDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise HTTPException(
            status_code=status.HTTP_401_UNAUTHORIZED,
            detail="Not authenticated",
            headers={"WWW-Authenticate": "Bearer"},
        )
    expected = settings.api_token.get_secret_value().encode()
    if not secrets.compare_digest(credentials.credentials.encode(), expected):
        raise HTTPException(
            status_code=status.HTTP_401_UNAUTHORIZED,
            detail="Invalid token",
            headers={"WWW-Authenticate": "Bearer"},
        )


AuthDep = Depends(require_token)
