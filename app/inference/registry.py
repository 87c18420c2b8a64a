"""The registry of loaded models: scans ``model_store/``, verifies each model's sha256 and builds it.

A model whose files are missing or corrupt is not loaded; it is listed with ``loaded=False`` and the
reason, and the modes that need it report it as unavailable. Nothing here knows about HTTP.

The web process loads it with ``build=False``: every manifest read and every sha256 checked, exactly as a
worker does, but no network built. It only needs to know which models are there and sound (the cards and
which modes can run); building them would import torch and hold every network's weights in a process
that never runs one, which cost seconds of start-up on a shared core and a few hundred MiB.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.errors import ModelIntegrityError
from app.inference.model_store import (Manifest, latest_versions, load_network, read_manifest,
                                       verify_weights)

if TYPE_CHECKING:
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
    backend: str = "torch"   # what runs the network in the workers: "torch" or "onnxruntime"
    # with onnxruntime: graph file name -> sha256 of the ONNX files that serve it (empty until they exist)
    onnx: dict[str, str] = field(default_factory=dict)

    @property
    def tag(self) -> str:
        return f"{self.name}@{self.version}"


class ModelRegistry:
    """Loaded predictors by model name, plus a card for every model found (loaded or not)."""

    def __init__(self, predictors: dict[str, Predictor], cards: list[ModelCard],
                 pending_onnx: dict[str, Any] | None = None, store: Path | None = None) -> None:
        self.store = store  # the folder it was loaded from (None for an empty registry)
        self._predictors = predictors
        self._cards = cards
        # catalogue cards whose ONNX files a worker is still exporting: name -> find_bundle's arguments
        self._pending_onnx = dict(pending_onnx or {})
        self._sound = {c.name for c in cards if c.loaded}  # verified, whether built here or not

    @classmethod
    def load(cls, store: str | Path, names: Iterable[str] | None = None, build: bool = True,
             backend: str = "torch", onnx_cache: str | Path | None = None) -> ModelRegistry:
        """Every model of the store (or those of ``names``) at its newest version, verified; built into a
        :class:`Predictor` unless ``build`` is False (a catalogue: :meth:`has` and the cards, no :meth:`get`).

        ``backend`` "onnxruntime": each predictor runs the model's ONNX graphs (shipped in its version
        folder, or exported once into ``onnx_cache`` keyed by the weights' sha256; :mod:`app.inference.
        onnx_export`); a catalogue only reports them, and never exports."""
        if backend not in ("torch", "onnxruntime"):
            raise ValueError(f"unknown backend {backend!r}; choose torch or onnxruntime")
        if build:
            from app.inference.predictor import Predictor
        cache = Path(onnx_cache) if onnx_cache is not None else None
        pending: dict[str, Any] = {}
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
                onnx: dict[str, str] = {}
                if build:
                    net, manifest = load_network(vdir, manifest)
                    if backend == "onnxruntime":
                        net, onnx = _onnx_engine(vdir, manifest, net, cache)
                    else:  # the ONNX graphs are exported from the unfolded module, the weights in the store
                        from app.nets.folding import fold_batch_norms
                        from app.nets.memory_layout import to_channels_last

                        net = to_channels_last(fold_batch_norms(net))
                else:
                    verify_weights(vdir, manifest)
                    if backend == "onnxruntime":
                        onnx = _onnx_checksums(vdir, manifest, cache)
                        if not onnx:
                            pending[name] = (vdir, manifest, cache)
            except ModelIntegrityError as exc:
                log.error("model %s not loaded: %s", name, exc)
                cards.append(ModelCard(name, vdir.name, manifest.architecture if manifest else "?",
                                       manifest.profile if manifest else "?", manifest.sha256 if manifest else "",
                                       False, manifest.metrics if manifest else {}, str(exc)))
                continue
            if build:
                predictors[name] = Predictor(net, manifest)
            cards.append(ModelCard(name, manifest.version, manifest.architecture, manifest.profile,
                                   manifest.sha256, True, manifest.metrics, backend=backend, onnx=onnx))
        return cls(predictors, cards, pending, store)

    @classmethod
    def empty(cls) -> ModelRegistry:
        return cls({}, [])

    def cards(self) -> list[ModelCard]:
        if self._pending_onnx:  # the workers export at start-up: report their files once they are written
            for i, card in enumerate(self._cards):
                if card.name in self._pending_onnx:
                    onnx = _onnx_checksums(*self._pending_onnx[card.name])
                    if onnx:
                        self._cards[i] = replace(card, onnx=onnx)
                        del self._pending_onnx[card.name]
        return list(self._cards)

    def has(self, name: str) -> bool:
        """Whether model ``name`` is in the store and verified (built or, in a catalogue, not)."""
        return name in self._sound

    def get(self, name: str) -> Predictor:
        try:
            return self._predictors[name]
        except KeyError:
            why = "is not built in this process (a catalogue)" if name in self._sound else "is not loaded"
            raise KeyError(f"model {name!r} {why}") from None

    def card(self, name: str) -> ModelCard | None:
        return next((c for c in self._cards if c.name == name), None)

    def tag(self, name: str) -> str:
        """``name@version`` of a verified model (built or not)."""
        card = self.card(name)
        if card is None or not card.loaded:
            raise KeyError(f"model {name!r} is not loaded")
        return card.tag


def _onnx_engine(vdir: Path, manifest: Manifest, net: Any, cache: Path | None) -> tuple[Any, dict[str, str]]:
    """The ONNX Runtime engine of a built network (its graphs exported first if need be) and their checksums.
    An export that fails or misses PyTorch refuses the model, as corrupt weights do."""
    try:
        from app.inference.engines import onnx_engine
        from app.inference.onnx_export import ensure_bundle
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"the onnxruntime backend needs the optional extra: pip install -c "
                                  f"constraints.txt '.[onnx]' ({exc})") from None
    try:
        bundle = ensure_bundle(vdir, manifest, net, cache)
    except ModelIntegrityError:
        raise
    except Exception as exc:  # the exporter's many error types: the model is refused with the reason
        raise ModelIntegrityError(f"ONNX export of {manifest.name} {manifest.version} failed: "
                                  f"{type(exc).__name__}: {exc}") from exc
    return onnx_engine(manifest, bundle, net), bundle.checksums()


def _onnx_checksums(vdir: Path, manifest: Manifest, cache: Path | None) -> dict[str, str]:
    """The checksums of the model's ONNX files where they exist already (a catalogue never exports)."""
    from app.inference.onnx_files import find_bundle

    bundle = find_bundle(vdir, manifest.name, manifest.architecture, manifest.config, manifest.sha256, cache)
    return bundle.checksums() if bundle is not None else {}
