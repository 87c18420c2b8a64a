"""Domain errors raised by the engine and the services. They know nothing of HTTP; the API layer maps
each class to one status code and a problem+json body."""

from __future__ import annotations

from app.geometry.errors import RigError


class TeleWideError(Exception):
    """Base class of every error a caller can act on."""


class InvalidInput(TeleWideError, ValueError):
    """A request's images or parameters are wrong (bad value, wrong size, off-image focus point)."""


class UnsupportedMedia(TeleWideError, ValueError):
    """An upload is not a decodable PNG/JPEG (or .npy/KITTI PNG for disparities)."""


class PayloadTooLarge(TeleWideError, ValueError):
    """An upload is over the byte limit, or declares more pixels than the limit."""


class ModelUnavailable(TeleWideError):
    """A mode needs a model that is not in the model store; the message names it and what would work."""


class ModelIntegrityError(TeleWideError):
    """A model file does not match the sha256 in its manifest, or its manifest is malformed."""


class Overloaded(TeleWideError):
    """The job queue is full; retry after ``retry_after_s``."""

    def __init__(self, message: str, retry_after_s: int = 1) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


class JobTimeout(TeleWideError):
    """A job waited or ran past the request timeout and was dropped."""


class WorkerCrashed(TeleWideError):
    """The worker running a job died; the job is lost, the worker is replaced."""


class PoisonInput(WorkerCrashed):
    """A job killed the worker that ran it and, retried once on a fresh worker, killed that one too; it is
    not retried again."""


__all__ = ["TeleWideError", "InvalidInput", "UnsupportedMedia", "PayloadTooLarge", "ModelUnavailable",
           "ModelIntegrityError", "Overloaded", "JobTimeout", "WorkerCrashed", "PoisonInput", "RigError"]
