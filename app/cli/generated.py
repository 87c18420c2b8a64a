"""openapi and demo-examples: the committed files that are generated from the code."""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_openapi(args) -> int:
    from app.api.export_openapi import OPENAPI_PATH, export

    return export(args.out or OPENAPI_PATH, args.check)


def cmd_demo_examples(args) -> int:
    from app.demo_examples import EXAMPLES_DIR, write_examples

    write_examples(args.out or EXAMPLES_DIR)
    return 0


def add_openapi(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("openapi", help="write openapi.yaml from the app, or check it")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--check", action="store_true", help="compare instead of writing; exit 1 if it differs")
    p.set_defaults(func=cmd_openapi)


def add_demo_examples(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo-examples", help="write the demo page's example pairs (app/static/examples)")
    p.add_argument("--out", type=Path, default=None)
    p.set_defaults(func=cmd_demo_examples)
