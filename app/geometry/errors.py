"""The rig's errors: shared by the rig, its maps and its estimation, so they live below all three."""

from __future__ import annotations


class RigError(ValueError):
    """The wide image, the tele image and the rig description do not fit together."""


class RigUnreliable(RigError):
    """``rig=auto`` could not locate the tele well enough to trust it; the message says why and what to pass."""
