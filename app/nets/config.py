"""JSON round trip for the frozen config dataclasses of the networks.

A network's config is stored next to its weights (``model_store/<model>/config.json``), so it must
survive ``json.dumps``/``json.loads`` unchanged: tuples become lists on the way out and tuples again on
the way in, nested configs become nested dicts. Unknown keys are refused so that a typo in a stored
config fails loudly instead of silently falling back to a default.
"""

from __future__ import annotations

from typing import Any, TypeVar

from app.dataclass_io import config_from_dict, config_to_dict

C = TypeVar("C", bound="SerializableConfig")


class SerializableConfig:
    """Mixin for ``@dataclass(frozen=True)`` configs: ``to_dict()`` / ``from_dict()``
    (see :mod:`app.dataclass_io`)."""

    def to_dict(self) -> dict[str, Any]:
        return config_to_dict(self)

    @classmethod
    def from_dict(cls: type[C], data: dict[str, Any]) -> C:
        return config_from_dict(cls, data)
