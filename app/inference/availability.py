"""Which fusion modes can run with the models at hand, and what a request that names no mode or stereo
source gets. Pure bookkeeping over :data:`app.inference.modes.FUSION_MODES` and a registry's ``has``: the
web process answers these questions without importing the pipeline (and with it torch and the networks),
the workers' pipelines answer them the same way because :class:`app.inference.pipeline.Pipeline` is one.
"""

from __future__ import annotations

from typing import Protocol

from app.errors import InvalidInput, ModelUnavailable
from app.inference.modes import DEFAULT_MODE, FALLBACK_MODE, FUSION_MODES, StereoSource


class HasModels(Protocol):
    def has(self, name: str) -> bool: ...


class ModeAvailability:
    """The modes of ``FUSION_MODES`` against the verified models of ``registry``."""

    def __init__(self, registry: HasModels, preferred_stereo: StereoSource | str = StereoSource.classical) -> None:
        self.registry = registry
        self.preferred_stereo = StereoSource(preferred_stereo)

    def availability(self, mode: str, stereo: StereoSource | str) -> tuple[bool, str | None]:
        """Whether ``mode`` can run with ``stereo`` and the loaded models; if not, a reason a person can act on."""
        if mode not in FUSION_MODES:
            return False, f"unknown mode {mode!r}; choose one of {', '.join(FUSION_MODES)}"
        try:
            stereo = StereoSource(stereo)
        except ValueError:
            return False, f"unknown stereo source {stereo!r}; choose learned or classical"
        missing = [m for m in FUSION_MODES[mode].models(stereo) if not self.registry.has(m)]
        if not missing:
            return True, None
        alternatives = sorted({f"{n} (stereo={s.value})" for n, fm in FUSION_MODES.items() for s in StereoSource
                               if all(self.registry.has(m) for m in fm.models(s))})
        hint = f"; modes that work with the loaded models: {', '.join(alternatives)}" if alternatives else ""
        return False, (f"mode {mode!r} with stereo={stereo.value} needs model(s) {', '.join(missing)}, which "
                       f"{'is' if len(missing) == 1 else 'are'} not in the model store{hint}")

    def default_mode(self, preferred: str = DEFAULT_MODE) -> str:
        """``preferred`` when some stereo source can run it with the loaded models, else ``FALLBACK_MODE``
        (``prop``, which always can with stereo=classical)."""
        return preferred if any(self.availability(preferred, s)[0] for s in StereoSource) else FALLBACK_MODE

    def default_stereo(self, mode: str) -> StereoSource:
        """The stereo source of a request that names none: ``preferred_stereo`` when the mode can run with it,
        else the other source when that can run, else ``preferred_stereo`` (whose error names what is missing).

        The default preference is classical: SGBM measures better inside the tele FOV than the shipped lite
        MT-TW-SMNet (docs/models.md), so loading that model must not silently make answers worse."""
        other = next(s for s in StereoSource if s != self.preferred_stereo)
        for source in (self.preferred_stereo, other):
            if self.availability(mode, source)[0]:
                return source
        return self.preferred_stereo

    def check(self, mode: str, stereo: StereoSource | str) -> None:
        ok, reason = self.availability(mode, stereo)
        if ok:
            return
        if mode not in FUSION_MODES or stereo not in {s.value for s in StereoSource} | set(StereoSource):
            raise InvalidInput(reason)
        raise ModelUnavailable(reason)
