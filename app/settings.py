"""Service settings, read from ``TW_*`` environment variables (or passed to ``create_app``).

The defaults serve the repository's ``model_store/`` with no configuration. Validators refuse values
that cannot work (no workers, a zero timeout, an unknown fusion mode) at start-up, with a message that
names the variable, instead of failing later on a request.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, PrivateAttr, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from app.credentials import check_secret, read_keys_file
from app.geometry.working_size import DEFAULT_WORK_PIXELS, MIN_WORK_PIXELS
from app.inference.cpu_budget import available_cpus, threads_per_worker
from app.inference.modes import DEFAULT_MODE, FUSION_MODES
from app.inference.onnx_files import default_cache

log = logging.getLogger(__name__)

#: ``model_store/`` beside the ``app`` package, i.e. at the repository root in a checkout.
DEFAULT_MODEL_STORE = Path(__file__).resolve().parent.parent / "model_store"


class Settings(BaseSettings):
    """Everything the service reads at start-up; every field is also ``TW_<FIELD>`` in the environment."""

    # hide_input_in_errors: a refused value is never echoed, since it may be a token or a key.
    model_config = SettingsConfigDict(env_prefix="TW_", extra="forbid", frozen=True, hide_input_in_errors=True)

    model_store: Path = Field(DEFAULT_MODEL_STORE, description="The model store folder (model_store/<name>/<version>/).")
    # One worker with every available CPU as its threads: one copy of the models in memory, and a single
    # request uses all the cores (convolutions and the classical stages are multi-threaded), which cuts
    # the latency a client sees. Several single-threaded workers trade that for throughput under load and
    # for crash isolation; set e.g. TW_WORKERS=2 (the threads follow) for that.
    workers: int = Field(1, ge=1, le=64, description="Worker processes; each loads every model once.")
    threads_per_worker: int | None = Field(
        None, ge=1, le=256, description="torch/OpenCV threads inside each worker; unset: the CPUs available to "
                                        "the process (affinity and cgroup quota) divided by the workers.")
    queue_size: int = Field(8, ge=0, le=10_000,
                            description="Jobs that may wait for a free worker; one more gets 503 at once.")
    request_timeout_s: float = Field(60.0, gt=0, le=3600,
                                     description="A request waiting or running longer gets 504; a job still "
                                                 "waiting by then is dropped, never run.")
    max_upload_bytes: int = Field(64 * 1024 * 1024, ge=1024,
                                  description="Limit on a request body, checked while it streams in.")
    max_pixels: int = Field(4096 * 4096, ge=64 * 64,
                            description="Limit on the pixels an image declares in its header, checked "
                                        "before it is decoded.")
    work_pixels: int = Field(DEFAULT_WORK_PIXELS, ge=MIN_WORK_PIXELS,
                             description="Working budget: a wide image with more pixels is matched, completed and "
                                         "fused on a grid of at most this many pixels with its aspect, and the "
                                         "disparity comes back to the input size (edge-aware); a request may ask "
                                         "for another budget with work_pixels. Smaller pairs run at their own size.")
    max_work_pixels: int = Field(4_000_000, ge=MIN_WORK_PIXELS,
                                 description="The largest working budget a request may ask for (work_pixels); "
                                             "time and memory grow with it.")
    default_mode: str = Field(DEFAULT_MODE, description="Fusion mode of requests that do not name one; when the "
                                                        "loaded models cannot run it, prop (needs no model).")
    default_stereo: Literal["classical", "learned"] = Field(
        "classical", description="Stereo source of requests that do not name one, when the mode can run with it "
                                 "(else the other one). classical: SGBM measures better than the shipped lite "
                                 "MT-TW-SMNet (docs/models.md).")
    start_method: Literal["spawn", "forkserver", "fork"] = Field(
        "spawn", description="multiprocessing start method of the workers (spawn: no inherited torch state).")
    warmup: bool = Field(True, description="Each worker runs each pipeline stage once on a small pair, and checks "
                                           "the answer, before it is ready.")
    shutdown_grace_s: float = Field(10.0, ge=0, le=600,
                                    description="On SIGTERM/SIGINT, how long the jobs already accepted may take to "
                                                "finish before the workers are killed.")
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = "INFO"
    # torch by default: on the 2-core benchmark host ONNX Runtime was slower on every row of
    # benchmarks/engine_bench.py (docs/onnx.md); both backends pass the parity test.
    backend: Literal["torch", "onnxruntime"] = Field(
        "torch", description="What runs the networks in the workers: torch (the PyTorch modules) or onnxruntime "
                             "(their ONNX graphs, exported once per weights sha256; needs the .[onnx] extra).")
    onnx_cache: Path = Field(default_factory=default_cache,
                             description="Where the onnxruntime backend exports graphs that the model store does not "
                                         "ship (one folder per weights sha256).")
    # Who may call what (app/api/security.py). Secrets: masked in repr, never logged or echoed in errors.
    admin_token: SecretStr | None = Field(
        None, description="The operator token of management (PUT /v1/fusion-modes/default), sent as 'Authorization: "
                          "Bearer <token>'; unset: management is closed (403).")
    api_keys: Annotated[tuple[SecretStr, ...], NoDecode] = Field(
        (), description="Client API keys, comma-separated. With keys (here or in api_keys_file) inference and the "
                        "catalogue reads need one, as 'X-API-Key: <key>' or 'Authorization: Bearer <key>'; "
                        "without any they are open.")
    api_keys_file: Path | None = Field(
        None, description="A file of client API keys, one a line (blank lines and lines starting with # are "
                          "skipped), read at start-up; its keys are added to api_keys.")
    _file_keys: tuple[str, ...] = PrivateAttr(())

    @field_validator("default_mode")
    @classmethod
    def _known_mode(cls, v: str) -> str:
        if v not in FUSION_MODES:
            raise ValueError(f"unknown fusion mode {v!r}; choose one of {', '.join(FUSION_MODES)}")
        return v

    @field_validator("request_timeout_s", "shutdown_grace_s")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError("must be a finite number of seconds")
        return v

    @field_validator("backend")
    @classmethod
    def _backend_installed(cls, v: str) -> str:
        if v == "onnxruntime":
            import importlib.util

            missing = [m for m in ("onnxruntime", "onnx", "onnxscript") if importlib.util.find_spec(m) is None]
            if missing:
                raise ValueError(f"backend onnxruntime needs {', '.join(missing)}: pip install -c constraints.txt "
                                 "'.[onnx]'")
        return v

    @field_validator("start_method")
    @classmethod
    def _start_method_exists(cls, v: str) -> str:
        if v not in multiprocessing.get_all_start_methods():
            raise ValueError(f"start method {v!r} is not available here; "
                             f"choose one of {', '.join(multiprocessing.get_all_start_methods())}")
        return v

    @field_validator("admin_token")
    @classmethod
    def _usable_token(cls, v: SecretStr | None) -> SecretStr | None:
        if v is not None:
            check_secret(v.get_secret_value(), "TW_ADMIN_TOKEN", "unset it to keep management closed")
        return v

    @field_validator("api_keys", mode="before")
    @classmethod
    def _split_keys(cls, v: object) -> object:
        return [k.strip() for k in v.split(",")] if isinstance(v, str) else v

    @field_validator("api_keys")
    @classmethod
    def _usable_keys(cls, v: tuple[SecretStr, ...]) -> tuple[SecretStr, ...]:
        for i, k in enumerate(v):
            if len(v) == 1:
                check_secret(k.get_secret_value(), "TW_API_KEYS", "unset it to leave the routes open")
            else:
                check_secret(k.get_secret_value(), f"TW_API_KEYS key {i + 1} of {len(v)}", "remove the extra comma")
        return v

    @field_validator("api_keys_file", mode="before")
    @classmethod
    def _named_file(cls, v: object) -> object:
        if isinstance(v, str) and not v.strip():
            raise ValueError("TW_API_KEYS_FILE is empty; name the file, or unset it")
        return v

    @model_validator(mode="after")
    def _read_keys_file(self) -> Settings:
        if self.api_keys_file is not None:
            self._file_keys = read_keys_file(self.api_keys_file)
        if self.admin_token is not None and self.admin_token.get_secret_value() in self.client_keys:
            raise ValueError("admin_token is also a client API key, so every client could change the default mode; "
                             "give the operator a token of its own")
        return self

    @model_validator(mode="after")
    def _work_budget_within_its_limit(self) -> Settings:
        if self.work_pixels > self.max_work_pixels:
            raise ValueError(f"work_pixels ({self.work_pixels}) is above max_work_pixels ({self.max_work_pixels}); "
                             "raise TW_MAX_WORK_PIXELS or lower TW_WORK_PIXELS")
        return self

    @model_validator(mode="after")
    def _store_exists(self) -> Settings:
        # The default store may be absent in an installed package (the classical modes still work);
        # a store someone named and that is not there is a typo, so it is refused.
        if "model_store" in self.model_fields_set and not self.model_store.is_dir():
            raise ValueError(f"model_store {str(self.model_store)!r} is not a folder")
        cpus = available_cpus()
        if self.workers * self.worker_threads > cpus:
            log.warning("workers x threads_per_worker = %d x %d oversubscribes the %d CPUs available to this "
                        "process; under load the threads wait for each other", self.workers, self.worker_threads, cpus)
        return self

    @property
    def client_keys(self) -> tuple[str, ...]:
        """Every client API key: ``api_keys``, then the keys of ``api_keys_file``; empty when the client routes
        are open."""
        return tuple(dict.fromkeys([k.get_secret_value() for k in self.api_keys] + list(self._file_keys)))

    @property
    def worker_threads(self) -> int:
        """torch/OpenCV threads per worker: ``threads_per_worker``, or an equal share of the available CPUs."""
        return self.threads_per_worker or threads_per_worker(self.workers)
