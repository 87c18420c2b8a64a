"""What several commands share: argument types, the default model store and the networks' backend options."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_STORE = Path(__file__).resolve().parents[2] / "model_store"


def _pair(text: str, kind=int, n: int = 2) -> tuple:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != n:
        raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers, got {text!r}")
    try:
        return tuple(kind(p) for p in parts)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _rect(text: str) -> tuple[int, int, int, int]:
    return _pair(text, int, 4)


def _hw(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HxW such as 192x640, got {text!r}") from None
    return h, w


def _add_backend_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", default="torch", choices=["torch", "onnxruntime"],
                   help="what runs the networks: PyTorch, or their ONNX graphs in ONNX Runtime (the .[onnx] "
                        "extra; exported once per weights sha256, docs/onnx.md)")
    p.add_argument("--onnx-cache", type=Path, default=None,
                   help="where ONNX graphs are exported to (default ~/.cache/tele-wide-depth/onnx)")
