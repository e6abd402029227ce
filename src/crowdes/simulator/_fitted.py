"""What a simulator checkpoint fitted for its output (read-only): the smoothing per annotation kind,
fitted on the real agents' rollouts and on the pipeline's own crowds, and the annotation process
to imitate (``crowdes train simulator`` / ``crowdes train smoothing`` write them)."""

from __future__ import annotations

from typing import Any

from crowdes.errors import ValidationError
from crowdes.scenario import AnnotationEmulation
from crowdes.simulator._rules import ANNOTATION_KINDS, RolloutRules

__all__ = ["FittedOutput"]


def _checked_kind(annotation: str | None) -> str | None:
    """``annotation`` itself, or a ValidationError for a kind that is not one of ANNOTATION_KINDS."""
    if annotation is not None and annotation not in ANNOTATION_KINDS:
        raise ValidationError(f"annotation must be one of {ANNOTATION_KINDS} or None, got {annotation!r}")
    return annotation


class FittedOutput:
    """The fitted output tables of a checkpoint's ``meta`` (a :class:`~crowdes.simulator.Simulator` base).

    Attributes:
        meta: The checkpoint's summary (``output_smoothing``, ``crowd_smoothing``, ...).
        rules: The rollout rules (their ``smoothing_s`` is the fallback sigma).
    """

    meta: dict[str, Any]
    rules: RolloutRules

    @property
    def output_smoothing(self) -> dict[str, float]:
        """Output smoothing (s) fitted per annotation kind on the training recordings (may be empty)."""
        return self._sigmas("output_smoothing")

    @property
    def crowd_smoothing(self) -> dict[str, float]:
        """Output smoothing (s) of the whole pipeline, fitted per annotation kind on generated crowds of
        the training maps (:func:`crowdes.training.fit_crowd_smoothing`; may be empty)."""
        return self._sigmas("crowd_smoothing")

    def _sigmas(self, key: str) -> dict[str, float]:
        """The sigmas (s) of the fitted table ``meta[key]``: kinds -> s, without the fit's scores and grid."""
        table = self.meta.get(key) or {}
        return {str(k): float(v) for k, v in table.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}

    def smoothing_for(self, annotation: str | None) -> float:
        """Output smoothing sigma (s) for tracks compared with ground truth of this annotation kind.

        The checkpoint's value fitted on generated crowds for ``annotation`` (see
        :func:`annotation_kind`), else its value fitted on the real agents' rollouts, else
        ``rules.smoothing_s`` (which a checkpoint with a crowd fit sets to the fit's default).
        """
        if _checked_kind(annotation) is not None:
            for table in (self.crowd_smoothing, self.output_smoothing):
                if annotation in table:
                    return table[annotation]
        return self.rules.smoothing_s

    def annotation_for(self, annotation: str | None) -> AnnotationEmulation | None:
        """The annotation process to pass tracks through before comparing them with ground truth of
        this kind (:func:`crowdes.scenario.emulate_annotation`, after smoothing with
        :meth:`smoothing_for`), when the crowd fit found one better than any smoothing; else None.
        """
        if _checked_kind(annotation) is None:
            return None
        entry = ((self.meta.get("crowd_smoothing") or {}).get("annotation") or {}).get(annotation)
        if not isinstance(entry, dict):
            return None
        return AnnotationEmulation(float(entry["interval_s"]), float(entry.get("noise_m", 0.0)),
                                   float(entry.get("noise_px", 0.0)))
