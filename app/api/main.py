"""Assembles the routers: the API router (served at /v1 and, unversioned, at /) and the root router."""

from __future__ import annotations

from fastapi import APIRouter

from app.api.routes import bokeh, catalog, demo, disparity, health

api_router = APIRouter()
api_router.include_router(disparity.router)
api_router.include_router(bokeh.router)
api_router.include_router(catalog.router)

root_router = APIRouter()
root_router.include_router(health.router)
root_router.include_router(demo.router)
