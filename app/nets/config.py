"""JSON round trip for the frozen config dataclasses of the networks.

A network's config is stored next to its weights (``model_store/<model>/config.json``), so it must
survive ``json.dumps``/``json.loads`` unchanged: tuples become lists on the way out and tuples again on
the way in, nested configs become nested dicts. Unknown keys are refused so that a typo in a stored
config fails loudly instead of silently falling back to a default.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, TypeVar

C = TypeVar("C", bound="SerializableConfig")


class SerializableConfig:
    """Mixin for ``@dataclass(frozen=True)`` configs: ``to_dict()`` / ``from_dict()``.

    Fields may be JSON scalars, tuples of scalars, or nested ``SerializableConfig`` dataclasses.
    Missing keys take the field's default (so a stored config stays readable after a new field with a
    default is added); unknown keys raise ``ValueError``.
    """

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if isinstance(value, SerializableConfig):
                value = value.to_dict()
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls: type[C], data: dict[str, Any]) -> C:
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"{cls.__name__}: unknown config keys {sorted(unknown)}")
        hints = typing.get_type_hints(cls)
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            hint = hints[name]
            if isinstance(hint, type) and issubclass(hint, SerializableConfig):
                value = hint.from_dict(value) if isinstance(value, dict) else value
            elif typing.get_origin(hint) is tuple and isinstance(value, list):
                value = tuple(value)
            kwargs[name] = value
        return cls(**kwargs)
