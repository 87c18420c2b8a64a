"""The API tests' harness: real apps (real worker processes, real model stores) driven through
httpx's ASGI transport with the lifespan run, one app per configuration, shared by the tests that need
it. The anyio backend is session-scoped so that the apps' event loop outlives single tests."""

from __future__ import annotations

import asyncio
import sys
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any, AsyncIterator

import httpx
import pytest

from app.main import create_app
from app.settings import Settings
from helpers import ADMIN_TOKEN

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # api_fakes must be importable in spawned workers (they inherit sys.path)
    sys.path.insert(0, str(HERE))

READY_TIMEOUT_S = 180.0


@pytest.fixture(scope="session")
def anyio_backend() -> str:
    return "asyncio"


async def wait_ready(client: httpx.AsyncClient, timeout_s: float = READY_TIMEOUT_S) -> None:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while True:
        r = await client.get("/readyz")
        if r.status_code == 200:
            return
        if loop.time() > deadline:
            raise AssertionError(f"service not ready after {timeout_s} s: {r.text}")
        await asyncio.sleep(0.1)


@asynccontextmanager
async def running_app(executor: Any = None, **settings: Any) -> AsyncIterator[tuple[Any, httpx.AsyncClient]]:
    """An app with its lifespan running and every worker ready, and a client for it."""
    settings.setdefault("threads_per_worker", 1)
    app = create_app(Settings(**settings), executor=executor)
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://testserver", timeout=120) as client:
            await wait_ready(client)
            yield app, client


@pytest.fixture(scope="session")
async def tiny(tiny_store: Path) -> AsyncIterator[httpx.AsyncClient]:
    """The tiny store (all three models): every mode with both stereo sources can run. Management takes
    ``helpers.ADMIN``; the other routes are open."""
    async with running_app(model_store=tiny_store, workers=1, queue_size=16, admin_token=ADMIN_TOKEN) as (_, client):
        yield client


@pytest.fixture(scope="session")
async def empty(empty_store: Path) -> AsyncIterator[httpx.AsyncClient]:
    """An empty store: only the classical modes can run. Management takes ``helpers.ADMIN``."""
    async with running_app(model_store=empty_store, workers=1, queue_size=16, admin_token=ADMIN_TOKEN) as (_, client):
        yield client
