"""Serve's status as this application reads it: its enums by name, and its replica states as the worker
states of /readyz."""

from __future__ import annotations

from typing import Any

# Serve's replica states -> the worker states of /readyz.
_REPLICA_STATES = {"RUNNING": "ready", "STARTING": "starting", "UPDATING": "starting", "RECOVERING": "starting",
                   "PENDING_MIGRATION": "ready", "STOPPING": "stopped", "STOPPED": "stopped"}


def _name(state: Any) -> str:
    """A Serve status enum (or its string) as its plain name."""
    return str(getattr(state, "value", state))
