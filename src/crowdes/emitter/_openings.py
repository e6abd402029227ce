"""Starts and ends at the scene's openings: people walk into and out of view where the walkable area meets
the image border (:meth:`crowdes.scene.Scene.openings`).

The diffusion model (and the layout's M_A) do not see a map's openings well: on a doorless corridor a
third of the default model's agents appeared and vanished in the middle. :func:`snap_to_openings` moves
a generated start or end that lies farther than ``radius_m`` from every opening onto the nearest one of
its walkable island (an end onto the nearest *other* opening than its start's, where there is one, so a
trip crosses the scene), at the point of the opening closest to it, half a metre inside the picture.
On a camera the training saw (a layout with its own ``opening_target``, ``EmitterConfig.seen_openings``)
a moved point keeps the trip's planned direction instead: the end goes on along start -> end to the
opening it meets first, the start back along it (on ZARA the nearest opening of a point on the
sidewalk is often the road's edge along the bottom border, where 2 % of the real trips end).
Points already near an opening are the model's, untouched.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from crowdes._types import FloatArray, IntArray
from crowdes.emitter._features import uv_to_world, world_to_uv
from crowdes.emitter._layout import Layout
from crowdes.scenario import opening_shares
from crowdes.scene import Openings, Scene

__all__ = ["OPENING_INSET_M", "fit_opening_fraction", "snap_probs", "snap_to_openings"]

OPENING_INSET_M = 0.5
"""How far inside the picture (m) a start or end moved onto an opening is placed."""


def _scene_openings(scene: Scene, layout: Layout) -> tuple[Openings, FloatArray, IntArray]:
    """The scene's openings, their inset midpoints' walkable islands and the inset points' offsets (cached)."""
    cache = layout._centroids
    if "openings" not in cache:
        op = scene.openings()
        comp = layout.navmesh.component(op.midpoints + OPENING_INSET_M * op.inward) if len(op) else np.zeros(0)
        cache["openings"] = (op, op.inward * OPENING_INSET_M, np.asarray(comp, np.int64))
    out: tuple[Openings, FloatArray, IntArray] = cache["openings"]
    return out


def _place(op: Openings, inset: FloatArray, k: IntArray, q: FloatArray) -> FloatArray:
    """Points ``q`` (N, 2) on openings ``k`` (N,), kept a quarter metre from their ends, moved inside."""
    a, b = op.segments[k, 0], op.segments[k, 1]
    d = b - a
    L = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
    t = np.sum((q - a) * d, axis=1) / L**2
    m = np.minimum(0.25 / L, 0.5)
    t = np.clip(t, m, 1.0 - m)
    out: FloatArray = a + t[:, None] * d + inset[k]
    return out


def _pick(dist: FloatArray, allowed: np.ndarray[Any, np.dtype[np.bool_]]) -> IntArray:
    """Per row, the index of the smallest ``dist`` among the ``allowed`` columns (-1 where none is)."""
    d = np.where(allowed, dist, np.inf)
    k = np.argmin(d, axis=1)
    out: IntArray = np.where(np.isfinite(d[np.arange(d.shape[0]), k]), k, -1).astype(np.int64)
    return out


def _ray_exit(op: Openings, s: FloatArray, e: FloatArray, allowed: np.ndarray[Any, np.dtype[np.bool_]],
              fallback: IntArray, fallback_q: FloatArray) -> tuple[IntArray, FloatArray]:
    """Per trip, the allowed opening that the ray from ``e`` onwards in the direction ``e - s`` meets first, and
    where (N, 2); ``fallback`` / ``fallback_q`` where it meets none (or the trip has no direction)."""
    a, b = op.segments[:, 0], op.segments[:, 1]  # (M, 2)
    d = e - s  # (N, 2)
    w = b - a  # (M, 2)
    den = d[:, None, 0] * w[None, :, 1] - d[:, None, 1] * w[None, :, 0]  # (N, M) cross(d, w)
    ae = a[None] - e[:, None]  # (N, M, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ae[..., 0] * w[None, :, 1] - ae[..., 1] * w[None, :, 0]) / den  # along the ray
        v = (ae[..., 0] * d[:, None, 1] - ae[..., 1] * d[:, None, 0]) / den  # along the opening
    hit = allowed & (np.abs(den) > 1e-12) & (t > 0) & (v >= 0) & (v <= 1)
    t = np.where(hit, t, np.inf)
    k = np.argmin(t, axis=1)
    rows = np.arange(e.shape[0])
    ok = np.isfinite(t[rows, k])
    q = np.where(ok[:, None], e + np.where(ok, t[rows, k], 0.0)[:, None] * d, fallback_q)
    return np.where(ok, k, fallback).astype(np.int64), q


def snap_probs(near: np.ndarray[Any, np.dtype[np.bool_]], target: float) -> float:
    """The snap probability that makes the expected share of points near an opening ``target``.

    ``near``: which of this batch's points already are; moving each of the others with probability
    ``p`` gives ``f0 + (1 - f0) p`` near openings, so ``p = (target - f0) / (1 - f0)`` (clipped to
    [0, 1]; 0 when the model already puts at least ``target`` there).

    >>> snap_probs(np.array([True, False, False, False]), 0.625)
    0.5
    """
    f0 = float(np.mean(near)) if near.size else 0.0
    if f0 >= 1.0:
        return 0.0
    return float(np.clip((target - f0) / (1.0 - f0), 0.0, 1.0))


def snap_to_openings(scene: Scene, layout: Layout, raw: FloatArray, generator: torch.Generator | None, *,
                     prob: float, radius_m: float, fraction: tuple[float, float] | None = None) -> FloatArray:
    """Raw agent vectors with far-from-opening starts and ends moved onto the scene's openings.

    Args:
        scene: The scene (its openings and the pixel <-> world mapping).
        layout: Its layout (the navmesh's islands; caches the openings).
        raw: (N, 7) raw vectors, start ``(u, v)`` in columns 3-4 and end in 5-6.
        generator: Source of the ``prob`` draws.
        prob: Probability that a start (end) farther than ``radius_m`` from every
            opening is moved (1 = always, 0 = never: ``raw`` unchanged).
        radius_m: Distance (m) from an opening within which a point counts as at it.
        fraction: ``(starts, ends)``: the shares of starts and ends near an opening that the
            snap aims at (per call, :func:`snap_probs`), in place of ``prob``; None = ``prob``.
            A layout with a camera's own fitted shares (``layout.opening_target``, from
            ``EmitterConfig.seen_openings``) aims at those instead.

    Returns:
        (N, 7) a copy of ``raw`` with moved starts / ends (a scene without
        openings, or ``prob = 0``: ``raw`` itself).
    """
    n = raw.shape[0]
    if layout.opening_target is not None:
        fraction = layout.opening_target
    if n == 0 or (prob <= 0.0 and fraction is None):
        return raw
    op, inset, comp_op = _scene_openings(scene, layout)
    if len(op) == 0:
        return raw
    u = torch.rand((2, n), generator=generator, dtype=torch.float64).numpy()
    nav = layout.navmesh
    s = nav.nearest_walkable(uv_to_world(scene, raw[:, 3:5]))  # where they will be (raw_to_agents projects)
    e = nav.nearest_walkable(uv_to_world(scene, raw[:, 5:7]))
    comp_s = nav.component(s)
    same = comp_op[None, :] == comp_s[:, None]  # (N, M) openings of the start's island
    ds, qs = op.distances(s)
    de, qe = op.distances(e)
    far_s, far_e = ds.min(axis=1) > radius_m, de.min(axis=1) > radius_m
    p_s = p_e = prob
    if fraction is not None:
        p_s, p_e = snap_probs(~far_s, fraction[0]), snap_probs(~far_e, fraction[1])
    move_s = far_s & (u[0] < p_s)
    ks = _pick(ds, same)
    rows = np.arange(n)
    qs_k = qs[rows, ks]
    if layout.opening_target is not None:
        # on a camera the training saw, a moved start / end keeps the trip's planned direction: the start
        # goes back along it to the opening the person came in by, the end on to the one they leave by
        ks, qs_k = _ray_exit(op, e, s, same, ks, qs_k)
    move_s &= ks >= 0
    s_new = s.copy()
    s_new[move_s] = _place(op, inset, ks[move_s], qs_k[move_s])
    # the opening the (new) start is at: an end moved onto an opening avoids it where the island has another
    ds_new = op.distances(s_new)[0]
    ks_at = _pick(ds_new, same)
    move_e = far_e & (u[1] < p_e)
    other = same & (np.arange(len(op))[None, :] != ks_at[:, None])
    ke = _pick(de, other)
    # an island with one opening: an end moves onto it only from a start away from it (a trip from the
    # door to the same door is no trip: it left at once, and a one-door room flickered with ~1-s agents)
    k_one = _pick(de, same)
    at_it = ds_new[rows, np.maximum(k_one, 0)] <= radius_m
    ke = np.where(ke >= 0, ke, np.where(at_it, -1, k_one))
    qe_k = qe[rows, ke]
    if layout.opening_target is not None:
        ke, qe_k = _ray_exit(op, s_new, e, other, ke, qe_k)
    move_e &= ke >= 0
    e_new = e.copy()
    e_new[move_e] = _place(op, inset, ke[move_e], qe_k[move_e])
    out = raw.copy()
    if move_s.any():
        out[move_s, 3:5] = world_to_uv(scene, s_new[move_s])
    if move_e.any():
        out[move_e, 5:7] = world_to_uv(scene, e_new[move_e])
    return out



def fit_opening_fraction(recordings: Any, *, radius_m: float = 1.0) -> tuple[float, float] | None:
    """The shares of real starts and ends within ``radius_m`` of an opening, on training recordings.

    :func:`crowdes.scenario.opening_shares` of each recording whose scene has an opening (starts
    of the agents that appear during it, ends of those that leave before its end: the trips the
    emitter learns from); each recording weighs the same.

    Args:
        recordings: Objects with ``scene`` (:class:`~crowdes.scene.Scene`) and ``tracks``.
        radius_m: Distance (m) within which a point counts as at an opening.

    Returns:
        ``(starts, ends)`` in [0, 1], or None when no recording's scene has an opening.
    """
    fs, fe = [], []
    for rec in recordings:
        if len(rec.scene.openings()) == 0:
            continue
        sh = opening_shares(rec.tracks, rec.scene, radius_m=radius_m)
        if sh.n_start:
            fs.append(sh.start)
        if sh.n_end:
            fe.append(sh.end)
    if not fs or not fe:
        return None
    return float(np.mean(fs)), float(np.mean(fe))
