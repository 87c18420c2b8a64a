"""Typed dependencies, so handler signatures read like documentation."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.services.inference import InferenceService


def get_service(request: Request) -> InferenceService:
    return request.app.state.service


def get_request_id(request: Request) -> str:
    return getattr(request.state, "request_id", "")


ServiceDep = Annotated[InferenceService, Depends(get_service)]
RequestIdDep = Annotated[str, Depends(get_request_id)]
