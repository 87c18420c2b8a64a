"""Writes the API contract, ``openapi.yaml`` at the repository root, from the app itself.

    python -m app.api.export_openapi            # regenerate openapi.yaml
    python -m app.api.export_openapi --check    # exit 1 if openapi.yaml differs from the app
"""

from __future__ import annotations

import argparse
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=OPENAPI_PATH)
    ap.add_argument("--check", action="store_true", help="compare instead of writing")
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        current = args.out.read_text() if args.out.is_file() else ""
        if yaml.safe_load(current or "{}") != yaml.safe_load(text):
            print(f"{args.out} is out of date; run: python -m app.api.export_openapi", file=sys.stderr)
            return 1
        print(f"{args.out} matches the app")
        return 0
    args.out.write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
