"""Compatibility re-export: :func:`separate_tracks` lives in :mod:`crowdes.scenario`."""

from crowdes.scenario._separation import separate_tracks

__all__ = ["separate_tracks"]
