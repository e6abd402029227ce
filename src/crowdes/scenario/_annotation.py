"""How hand annotation turns a walk into ground truth, measured and imitated.

Hand-annotated recordings are positions clicked at key instants and interpolated linearly
in between: ETH/HOTEL's ``obsmat.txt`` every 0.4 s, UCY splines at irregular control
points. Their per-frame tracks are straight between the keys, kinked at each key, and the
clicks are noisy by a few centimetres. Metrics that look at second differences (Kinem.'s
acceleration part) see mostly that noise. :func:`annotation_interval` measures the key
spacing of any tracks; :func:`emulate_annotation` passes generated tracks through the same
process (sample at the keys, add click noise, interpolate), so that they can be compared
with annotated ground truth like with like.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from crowdes.errors import ValidationError
from crowdes.scenario._scenario import CrowdScenario
from crowdes.scene import Scene

__all__ = ["AnnotationEmulation", "annotation_interval", "emulate_annotation"]

_KINK_M = 1e-6
"""A second difference above this (m) marks an annotation key (a kink of the interpolation) ..."""
_KINK_STEP = 0.02
"""... and above this share of the track's median step: a straight line in the image is straight
in the world too, but a perspective homography makes its speed drift a little every frame."""


class AnnotationEmulation(NamedTuple):
    """An annotation process to imitate (see :func:`emulate_annotation`).

    Attributes:
        interval_s: Time between two annotated keys, in seconds.
        noise_m: Standard deviation of the click noise per key and axis, in metres.
        noise_px: Standard deviation of the click noise per key and axis, in image
            pixels (an annotator clicks pixels: on a coarser camera the same click
            error is more metres); needs the tracks' scene.
    """

    interval_s: float
    noise_m: float = 0.0
    noise_px: float = 0.0


def annotation_interval(tracks: CrowdScenario, *, min_keys: int = 20) -> float | None:
    """Median time between the annotation keys of tracks, in seconds.

    A key is a frame where a track's second difference is non-zero (linear
    interpolation between keys is straight): above 1e-6 m and 2 % of the track's
    median step (a perspective camera's lines drift a little); the spacing of consecutive keys is
    pooled over all agents with at least 4 consecutive rows.

    Args:
        tracks: Any tracks.
        min_keys: Fewest key spacings needed for an answer.

    Returns:
        The median key spacing in seconds, or None with fewer than ``min_keys`` spacings.

    Example:
        >>> t = np.arange(0, 41)
        >>> x = np.interp(t, [0, 10, 20, 30, 40], [0.0, 1.0, 2.5, 3.0, 4.5])
        >>> s = CrowdScenario.from_arrays([0] * 41, t, x, np.zeros(41), fps=25)
        >>> annotation_interval(s, min_keys=2)
        0.4
    """
    if isinstance(min_keys, bool) or not isinstance(min_keys, (int, np.integer)) or min_keys < 1:
        raise ValidationError(f"annotation_interval: min_keys must be a whole number >= 1, got {min_keys!r}")
    gaps: list[np.ndarray] = []
    for a, b in zip(*tracks.agent_bounds, strict=True):
        if b - a < 4 or tracks.frame[b - 1] - tracks.frame[a] != b - a - 1:
            continue
        d2 = np.hypot(np.diff(tracks.x[a:b], 2), np.diff(tracks.y[a:b], 2))
        step = float(np.median(np.hypot(np.diff(tracks.x[a:b]), np.diff(tracks.y[a:b]))))
        keys = np.flatnonzero(d2 > max(_KINK_M, _KINK_STEP * step))
        if keys.size > 1:
            gaps.append(np.diff(keys))
    g = np.concatenate(gaps) if gaps else np.zeros(0)
    if g.size < max(int(min_keys), 1):
        return None
    return float(np.median(g) / tracks.fps)


def _number(name: str, value: object) -> float:
    """``value`` as a finite float, or a ValidationError naming the setting."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not np.isfinite(float(value)):
        raise ValidationError(f"emulate_annotation: {name} must be a finite number, got {value!r}")
    return float(value)


def emulate_annotation(tracks: CrowdScenario, *, interval_s: float, noise_m: float = 0.0,
                       noise_px: float = 0.0, scene: Scene | None = None, seed: int = 0) -> CrowdScenario:
    """Tracks as a hand annotation at ``interval_s`` with click noise ``noise_m`` would give them.

    Every track is sampled at the frames that are multiples of
    ``round(interval_s x fps)`` (the keys), each key moved by Gaussian noise of
    ``noise_m`` per axis (and by ``noise_px`` image pixels per axis, through the
    scene's homography), and the keys interpolated linearly back to every frame
    in between. Rows before a track's first key and after its last are dropped (an
    annotation starts and ends at a key); a track with fewer than two keys, or a
    run of frames broken by a gap, keeps only what lies between two consecutive keys.

    Args:
        tracks: Tracks with consecutive frames per agent (a rollout's output).
        interval_s: Seconds between keys (> 0; at least one frame).
        noise_m: Click noise, metres (>= 0).
        noise_px: Click noise, pixels of ``scene``'s image (>= 0).
        scene: The tracks' scene (needed for ``noise_px``; world tracks).
        seed: Seed of the noise.

    Returns:
        A new scenario (same fps, scene and coordinates; the params of the agents that remain).

    Raises:
        ValidationError: a non-positive interval, a negative noise, or pixel noise without a scene.

    Example:
        >>> s = CrowdScenario.from_arrays([0] * 9, range(9), np.arange(9.0) ** 2 / 8, np.zeros(9), fps=4)
        >>> emulate_annotation(s, interval_s=1.0).x.tolist()
        [0.0, 0.5, 1.0, 1.5, 2.0, 3.5, 5.0, 6.5, 8.0]
    """
    interval_s = _number("interval_s", interval_s)
    noise_m = _number("noise_m", noise_m)
    noise_px = _number("noise_px", noise_px)
    if not interval_s > 0:
        raise ValidationError(f"emulate_annotation: interval_s must be > 0 s, got {interval_s}")
    if not noise_m >= 0:
        raise ValidationError(f"emulate_annotation: noise_m must be >= 0 m, got {noise_m}")
    if not noise_px >= 0:
        raise ValidationError(f"emulate_annotation: noise_px must be >= 0 px, got {noise_px}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValidationError(f"emulate_annotation: seed must be a whole number >= 0, got {seed!r}")
    if noise_px and (scene is None or tracks.coords != "world"):
        raise ValidationError("emulate_annotation: noise_px needs world tracks and their scene (its homography)")
    period = max(1, round(interval_s * tracks.fps))
    rng = np.random.default_rng(seed)
    ids: list[np.ndarray] = []
    frames: list[np.ndarray] = []
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    types: list[np.ndarray] = []
    for a, b in zip(*tracks.agent_bounds, strict=True):
        f = tracks.frame[a:b]
        k = np.flatnonzero(f % period == 0)
        if k.size < 2:
            continue
        kx = tracks.x[a:b][k] + (rng.normal(0.0, noise_m, k.size) if noise_m else 0.0)
        ky = tracks.y[a:b][k] + (rng.normal(0.0, noise_m, k.size) if noise_m else 0.0)
        if noise_px and scene is not None:
            px = scene.world_to_pixels(np.stack([kx, ky], axis=1)) + rng.normal(0.0, noise_px, (k.size, 2))
            kx, ky = scene.pixels_to_world(px).T
        kf = f[k]
        # straight lines only between keys one period apart with every frame between them present:
        # each run of such keys is one stretch of output
        ok = np.r_[False, (np.diff(kf) == period) & (np.diff(k) == period), False]
        starts = np.flatnonzero(~ok[:-1] & ok[1:])  # first key of a run
        ends = np.flatnonzero(ok[:-1] & ~ok[1:])  # last key of a run
        for i0, i1 in zip(starts, ends, strict=True):
            seg = np.arange(kf[i0], kf[i1] + 1)
            ids.append(np.full(seg.size, tracks.agent_id[a]))
            types.append(np.full(seg.size, tracks.agent_type[a]))
            frames.append(seg)
            xs.append(np.interp(seg, kf[i0:i1 + 1], kx[i0:i1 + 1]))
            ys.append(np.interp(seg, kf[i0:i1 + 1], ky[i0:i1 + 1]))
    if not ids:
        empty = np.zeros(0)
        return CrowdScenario.from_arrays(empty.astype(np.int64), empty.astype(np.int64), empty, empty,
                                         fps=tracks.fps, scene=tracks.scene, coords=tracks.coords)
    aid = np.concatenate(ids)
    kept = set(np.unique(aid).tolist())
    return CrowdScenario.from_arrays(
        aid, np.concatenate(frames), np.concatenate(xs), np.concatenate(ys),
        agent_type=np.concatenate(types), fps=tracks.fps, scene=tracks.scene,
        coords=tracks.coords, params={k: v for k, v in tracks.params.items() if int(k) in kept},
    )
