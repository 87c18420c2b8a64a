"""The registry of loaded models: scans ``model_store/``, verifies each model's sha256 and builds it.

A model whose files are missing or corrupt is not loaded; it is listed with ``loaded=False`` and the
reason, and the modes that need it report it as unavailable. Nothing here knows about HTTP.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from app.errors import ModelIntegrityError
from app.inference.model_store import Manifest, load_network, read_manifest
from app.inference.predictor import Predictor

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ModelCard:
    name: str
    version: str
    architecture: str
    profile: str
    sha256: str
    loaded: bool
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str | None = None

    @property
    def tag(self) -> str:
        return f"{self.name}@{self.version}"


def _version_key(v: str) -> tuple:
    return tuple(int(p) if p.isdigit() else p for p in v.lstrip("v").replace("-", ".").split("."))


def latest_versions(store: Path) -> dict[str, Path]:
    """name -> folder of its highest version, for every model folder in the store."""
    found: dict[str, Path] = {}
    if not store.is_dir():
        return found
    for name_dir in sorted(p for p in store.iterdir() if p.is_dir()):
        versions = [p for p in name_dir.iterdir() if p.is_dir() and (p / "manifest.json").is_file()]
        if versions:
            found[name_dir.name] = max(versions, key=lambda p: _version_key(p.name))
    return found


class ModelRegistry:
    """Loaded predictors by model name, plus a card for every model found (loaded or not)."""

    def __init__(self, predictors: dict[str, Predictor], cards: list[ModelCard]) -> None:
        self._predictors = predictors
        self._cards = cards

    @classmethod
    def load(cls, store: str | Path, names: Iterable[str] | None = None) -> ModelRegistry:
        store = Path(store)
        wanted = set(names) if names is not None else None
        predictors: dict[str, Predictor] = {}
        cards: list[ModelCard] = []
        for name, vdir in latest_versions(store).items():
            if wanted is not None and name not in wanted:
                continue
            manifest: Manifest | None = None
            try:
                manifest = read_manifest(vdir)
                if manifest.name != name:
                    raise ModelIntegrityError(f"{vdir}: manifest names {manifest.name!r}, folder is {name!r}")
                net, manifest = load_network(vdir, manifest)
            except ModelIntegrityError as exc:
                log.error("model %s not loaded: %s", name, exc)
                cards.append(ModelCard(name, vdir.name, manifest.architecture if manifest else "?",
                                       manifest.profile if manifest else "?", manifest.sha256 if manifest else "",
                                       False, manifest.metrics if manifest else {}, str(exc)))
                continue
            predictors[name] = Predictor(net, manifest)
            cards.append(ModelCard(name, manifest.version, manifest.architecture, manifest.profile,
                                   manifest.sha256, True, manifest.metrics))
        return cls(predictors, cards)

    @classmethod
    def empty(cls) -> ModelRegistry:
        return cls({}, [])

    def cards(self) -> list[ModelCard]:
        return list(self._cards)

    def has(self, name: str) -> bool:
        return name in self._predictors

    def get(self, name: str) -> Predictor:
        try:
            return self._predictors[name]
        except KeyError:
            raise KeyError(f"model {name!r} is not loaded") from None

    def card(self, name: str) -> ModelCard | None:
        return next((c for c in self._cards if c.name == name), None)

    def tag(self, name: str) -> str:
        return self.get(name).tag
