"""Writes the API contract, ``openapi.yaml`` at the repository root, from the app itself.

    python -m app openapi            # regenerate openapi.yaml
    python -m app openapi --check    # exit 1 if openapi.yaml differs from the app
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import yaml

OPENAPI_PATH = Path(__file__).resolve().parents[2] / "openapi.yaml"


def openapi_document() -> dict[str, Any]:
    """The app's OpenAPI document as plain JSON types (no app is started: nothing is loaded)."""
    from app.main import create_app
    from app.settings import Settings

    return json.loads(json.dumps(create_app(Settings()).openapi()))


def render(doc: dict[str, Any] | None = None) -> str:
    return yaml.safe_dump(doc or openapi_document(), sort_keys=False, allow_unicode=True, width=110)


def export(out: Path = OPENAPI_PATH, check: bool = False) -> int:
    """Write the contract to ``out``, or with ``check`` only compare; returns the exit status."""
    text = render()
    if check:
        current = out.read_text() if out.is_file() else ""
        if yaml.safe_load(current or "{}") != yaml.safe_load(text):
            print(f"{out} is out of date; run: python -m app openapi", file=sys.stderr)
            return 1
        print(f"{out} matches the app")
        return 0
    out.write_text(text)
    print(f"wrote {out}")
    return 0
