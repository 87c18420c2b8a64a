"""serve: the REST service, on the local host or on Ray Serve."""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_serve(args) -> int:
    import os

    from app.deploy import record_stop_signals

    # Before the host's imports (a third of a second for uvicorn's, seconds for Ray's).
    stop_signals = record_stop_signals()
    if args.store:
        os.environ["TW_MODEL_STORE"] = str(args.store)
    if args.backend:
        os.environ["TW_BACKEND"] = args.backend
    if args.onnx_cache:
        os.environ["TW_ONNX_CACHE"] = str(args.onnx_cache)
    if args.engine == "ray":
        try:
            from app.deploy.ray_serve import serve_forever
        except ModuleNotFoundError as exc:
            if (exc.name or "").split(".")[0] != "ray":
                raise
            raise SystemExit("error: --engine ray needs Ray Serve, an optional extra: "
                             "pip install -c constraints.txt '.[ray]'") from None

        return serve_forever(args.host, args.port, args.serve_config, args.store, stop_signals=stop_signals)
    from app.deploy.local import main as serve_local

    serve_local(args.host, args.port, args.log_level, stop_signals=stop_signals)


def add_serve(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the REST service")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--engine", choices=["local", "ray"], default="local")
    p.add_argument("--serve-config", type=Path, default=None,
                   help="--engine ray: the Serve config (default docker/ray/serve.yaml)")
    p.add_argument("--store", type=Path, default=None)
    p.add_argument("--log-level", default="info")
    p.add_argument("--backend", default=None, choices=["torch", "onnxruntime"],
                   help="sets TW_BACKEND: what runs the networks in the workers (default torch)")
    p.add_argument("--onnx-cache", type=Path, default=None, help="sets TW_ONNX_CACHE")
    p.set_defaults(func=cmd_serve)
