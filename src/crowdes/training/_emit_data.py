"""Training material of the emitter: layout labels, agent windows, augmentation.

Everything here works on one recording at the emitter's frame rate (5 fps):

* :func:`layout_labels` -- the paper's labels: M_A from the start and end
  points of the agents that truly appear / leave (agents present at the first
  or last frame are excluded), M_P from log-counted trajectory occupancy, both
  blurred and max-normalised; P from the per-frame agent counts.
* :func:`agent_windows` -- for each window of ``T_w`` frames, the new agents'
  7-vectors (:data:`~crowdes.emitter.AGENT_FIELDS`) and the positions of the
  agents present just before the window (for M_D).
* :func:`dihedral_maps` / :func:`dihedral_points` -- the 8 flip/transpose
  augmentations, applied consistently to maps and normalised points.
* :func:`relabel_semantics` -- random plausible 7-class maps from a binary
  walkable map, so that the networks also see ``semantics_known`` inputs.
* :func:`crop_recording` -- a random sub-rectangle of a recording as a new
  scene (tracks cut at its border): with 4-6 training maps per split, crops
  are what keeps the networks from memorising the training layouts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from crowdes._types import FloatArray, IntArray
from crowdes.emitter import blur_normalise, cell_areas, scene_extent_m, scene_input_maps
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene, SemanticClass

__all__ = [
    "AgentWindow",
    "RecordingData",
    "agent_windows",
    "crop_recording",
    "dihedral_maps",
    "dihedral_points",
    "fit_groups",
    "fit_population_correlation",
    "layout_labels",
    "population_template",
    "prepare_recording",
    "relabel_semantics",
]


@dataclass(frozen=True)
class AgentWindow:
    """One training window.

    Attributes:
        agents: (n, 7) raw agent vectors of the agents appearing in the window.
        current_uv: (m, 2) normalised positions of the agents present at the
            frame before the window.
    """

    agents: FloatArray
    current_uv: FloatArray


@dataclass(frozen=True)
class RecordingData:
    """Everything the emitter trainer needs from one recording."""

    name: str
    scene_maps: FloatArray  # (9, R, R)
    appearance: FloatArray  # (R, R) label
    population_map: FloatArray  # (R, R) label
    population_hist: FloatArray  # (K,) label
    walkable_m2: float
    image_m2: float
    extent_m: tuple[float, float]
    windows: tuple[AgentWindow, ...]
    agents: FloatArray  # (N, 7) all truly appearing agents (statistics)
    mean_count: float


def _normalised(tracks: CrowdScenario, scene: Scene) -> FloatArray:
    px = scene.world_to_pixels(tracks.xy)
    return px / np.array([scene.width, scene.height], dtype=np.float64)


def layout_labels(
    tracks: CrowdScenario, scene: Scene, *, resolution: int, max_population: int,
    blur_cells: float = 1.0, n_frames: int | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The paper's layout labels for one recording.

    Args:
        tracks: World-metre tracks (any fps; counts are per frame of this fps).
        scene: The recording's scene.
        resolution: R.
        max_population: K.
        blur_cells: Gaussian sigma of the maps, in cells.
        n_frames: Frames of the recording (default ``tracks.n_frames``).

    Returns:
        (M_A (R, R), M_P (R, R), P histogram (K,) summing to 1).
    """
    r = resolution
    uv = _normalised(tracks, scene)
    inside = np.all((uv >= 0) & (uv < 1), axis=1)
    ij = np.floor(np.clip(uv, 0, 1 - 1e-9) * r).astype(np.int64)
    first, last = 0, (n_frames if n_frames is not None else tracks.n_frames) - 1
    starts, ends = tracks.agent_bounds
    a = np.zeros((r, r))
    for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
        if tracks.frame[s] > first and inside[s]:
            a[ij[s, 1], ij[s, 0]] = 1.0
        if tracks.frame[e - 1] < last and inside[e - 1]:
            a[ij[e - 1, 1], ij[e - 1, 0]] = 1.0
    occ = np.zeros((r, r))
    np.add.at(occ, (ij[inside, 1], ij[inside, 0]), 1.0)
    m_a = blur_normalise(a, blur_cells)
    m_p = blur_normalise(np.log1p(occ), blur_cells)
    counts = np.bincount(tracks.frame, minlength=last + 1)[: last + 1]
    hist = np.bincount(np.minimum(counts, max_population - 1), minlength=max_population).astype(np.float64)
    return m_a, m_p, hist / hist.sum()


def _pace(xy: FloatArray, n_frames: int, fps: float) -> float:
    if n_frames < 2:
        return float("nan")
    length = float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))
    return length / ((n_frames - 1) / fps)


def agent_windows(
    tracks: CrowdScenario, scene: Scene, *, window_frames: int, stride: int, n_frames: int | None = None,
) -> tuple[tuple[AgentWindow, ...], FloatArray]:
    """Training windows of one recording (tracks at the emitter's fps).

    Agents present at the recording's first frame did not *appear* and are not
    emitted (they are current agents of the first windows); windows holding an
    agent still present at the last frame are skipped (its end is unknown);
    windows with no new agent are skipped (nothing to denoise).

    Returns:
        (windows, all_agents): the windows and the (N, 7) vectors of every
        truly appearing, fully observed agent.
    """
    fps = tracks.fps
    last = (n_frames if n_frames is not None else tracks.n_frames) - 1
    uv = _normalised(tracks, scene)
    starts, ends = tracks.agent_bounds
    f0 = tracks.frame[starts]
    f1 = tracks.frame[ends - 1]
    vec = np.full((starts.size, 7), np.nan)
    for k, (s, e) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
        vec[k, 0] = tracks.agent_type[s]
        vec[k, 2] = _pace(tracks.xy[s:e], int(tracks.frame[e - 1] - tracks.frame[s] + 1), fps)
        vec[k, 3:5] = uv[s]
        vec[k, 5:7] = uv[e - 1]
    appearing = f0 > 0
    truncated = f1 >= last
    usable = appearing & ~truncated & np.isfinite(vec[:, 2])
    windows = []
    for t0 in range(1, last - window_frames + 2, stride):
        new = np.flatnonzero(appearing & (f0 >= t0) & (f0 < t0 + window_frames))
        if new.size == 0 or truncated[new].any():
            continue
        new = new[usable[new]]
        if new.size == 0:
            continue
        v = vec[new].copy()
        v[:, 1] = (f0[new] - t0 + 0.5) / window_frames
        rows = np.flatnonzero(tracks.frame == t0 - 1)
        windows.append(AgentWindow(agents=v, current_uv=uv[rows]))
    allv = vec[usable].copy()
    allv[:, 1] = np.nan
    return tuple(windows), allv


def dihedral_maps(maps: FloatArray, k: int) -> FloatArray:
    """Apply augmentation ``k`` in 0..7 to (..., R, R) maps (bit 0 h-flip, bit 1 v-flip, bit 2 transpose)."""
    m = maps
    if k & 4:
        m = np.swapaxes(m, -1, -2)
    if k & 1:
        m = m[..., :, ::-1]
    if k & 2:
        m = m[..., ::-1, :]
    return np.ascontiguousarray(m)


def dihedral_points(uv: FloatArray, k: int) -> FloatArray:
    """The same augmentation on (..., 2) normalised ``(u, v)`` points."""
    p = np.asarray(uv, dtype=np.float64).copy()
    if k & 4:
        p = p[..., ::-1].copy()
    if k & 1:
        p[..., 0] = 1.0 - p[..., 0]
    if k & 2:
        p[..., 1] = 1.0 - p[..., 1]
    return p


_WALK_CLASSES = (SemanticClass.SIDEWALK, SemanticClass.ROAD, SemanticClass.GRASS, SemanticClass.TREE)
_BLOCK_CLASSES = (SemanticClass.BUILDING, SemanticClass.STRUCTURE, SemanticClass.BUSH)


def relabel_semantics(scene_maps: FloatArray, rng: np.random.Generator) -> FloatArray:
    """A random plausible 7-class version of a (9, R, R) map input.

    Walkable area is split into sidewalk / road / grass / tree regions and the
    rest into building / structure / bush regions (smooth random fields, so the
    regions are blobs, not noise); the known flag is set. The walkable channel
    is unchanged, so the labels stay valid.
    """
    r = scene_maps.shape[-1]
    walk = scene_maps[0]
    out = scene_maps.copy()
    out[1:8] = 0.0

    def split(classes: tuple[SemanticClass, ...], bias: FloatArray) -> FloatArray:
        fields = ndimage.gaussian_filter(rng.standard_normal((len(classes), r, r)), (0, r / 10, r / 10))
        fields = fields / (fields.std() + 1e-9) + bias[:, None, None]
        onehot: FloatArray = np.eye(len(classes))[np.argmax(fields, axis=0)].transpose(2, 0, 1)
        return onehot

    wk = split(_WALK_CLASSES, np.array([1.0, 0.0, -0.5, -1.0]))
    bk = split(_BLOCK_CLASSES, np.array([0.5, 0.0, -0.5]))
    for i, c in enumerate(_WALK_CLASSES):
        out[1 + int(c)] += wk[i] * walk
    for i, c in enumerate(_BLOCK_CLASSES):
        out[1 + int(c)] += bk[i] * (1.0 - walk)
    out[8] = 1.0
    return out


def prepare_recording(
    name: str, tracks: CrowdScenario, scene: Scene, *, resolution: int, max_population: int,
    window_frames: int, stride: int, blur_cells: float = 1.0, n_frames: int | None = None,
) -> RecordingData:
    """Labels, windows and statistics of one recording (tracks at the emitter's fps)."""
    maps_in = scene_input_maps(scene, resolution)
    areas = cell_areas(scene, resolution)
    m_a, m_p, hist = layout_labels(tracks, scene, resolution=resolution, max_population=max_population,
                                   blur_cells=blur_cells, n_frames=n_frames)
    windows, allv = agent_windows(tracks, scene, window_frames=window_frames, stride=stride, n_frames=n_frames)
    nf = n_frames if n_frames is not None else tracks.n_frames
    counts = np.bincount(tracks.frame, minlength=nf)[:nf]
    return RecordingData(
        name=name, scene_maps=maps_in, appearance=m_a, population_map=m_p, population_hist=hist,
        walkable_m2=float((areas * maps_in[0]).sum()), image_m2=float(areas.sum()),
        extent_m=scene_extent_m(scene), windows=windows, agents=allv, mean_count=float(counts.mean()),
    )


def crop_recording(
    scene: Scene, tracks: CrowdScenario, rng: np.random.Generator, *, min_fraction: float = 0.5,
) -> tuple[Scene, CrowdScenario]:
    """A random axis-aligned crop of a recording (a new, smaller scene).

    The crop keeps ``min_fraction..1`` of each image axis. Tracks stay in the
    same world frame; rows outside the crop are dropped and an agent that
    leaves and re-enters the crop becomes a new agent per visit, so starts and
    ends are where people enter and leave the cropped view (as in a video of
    that view).

    Returns:
        (cropped scene, cut tracks); the tracks may be empty.
    """
    h, w = scene.height, scene.width
    ch = max(round(h * float(rng.uniform(min_fraction, 1.0))), 1)
    cw = max(round(w * float(rng.uniform(min_fraction, 1.0))), 1)
    r0 = int(rng.integers(0, h - ch + 1))
    c0 = int(rng.integers(0, w - cw + 1))
    shift = np.array([[1.0, 0.0, c0], [0.0, 1.0, r0], [0.0, 0.0, 1.0]])
    assert scene.semantic is not None and scene.walkable is not None
    sub = Scene(
        height=ch, width=cw, homography=scene.homography @ shift, fps=scene.fps, length=scene.length,
        name=f"{scene.name or 'scene'}[{r0}:{r0 + ch},{c0}:{c0 + cw}]",
        semantic=scene.semantic[r0:r0 + ch, c0:c0 + cw], walkable=scene.walkable[r0:r0 + ch, c0:c0 + cw],
        semantics_known=scene.semantics_known, walkable_classes=scene.walkable_classes,
    )
    px = scene.world_to_pixels(tracks.xy)
    inside = (px[:, 0] >= c0) & (px[:, 0] < c0 + cw) & (px[:, 1] >= r0) & (px[:, 1] < r0 + ch)
    aid, fr = tracks.agent_id, tracks.frame
    brk = np.ones(aid.size, dtype=bool)
    brk[1:] = (aid[1:] != aid[:-1]) | (fr[1:] != fr[:-1] + 1) | (inside[1:] != inside[:-1])
    seg = np.cumsum(brk) - 1
    keep = inside
    cut = CrowdScenario.from_arrays(
        seg[keep], fr[keep], tracks.x[keep], tracks.y[keep], agent_type=tracks.agent_type[keep], fps=tracks.fps,
    )
    return sub, cut


def fit_population_correlation(counts: list[np.ndarray], window_frames: int) -> tuple[float, int]:
    """Per-window correlation of the population level, fitted on recordings.

    The emitter's target ``N_P`` is the population at a window boundary and
    follows an AR(1) chain over P's quantiles (``EmitterConfig.population_correlation``).
    This fits that chain's ``rho`` as the lag-1 correlation of the normal
    scores (mid-rank quantiles) of each recording's agent count sampled at
    window boundaries, pooled over the recordings (each series standardised).

    Args:
        counts: Per recording, (T,) agents present at each frame (emitter fps).
        window_frames: T_w.

    Returns:
        ``(rho, pairs)``: rho clipped to [0, 0.95] (0 if there are no pairs),
        and the number of consecutive window pairs it rests on.

    >>> rho, n = fit_population_correlation([np.repeat([1, 1, 5, 5, 2, 2, 8, 8], 10)], 10)
    >>> n, round(rho, 2)
    (7, 0.4)
    """
    from scipy.stats import norm, rankdata

    num = den = 0.0
    pairs = 0
    for c in counts:
        w = np.asarray(c, dtype=np.float64)[::window_frames]
        if w.size < 3 or np.all(w == w[0]):
            continue
        z = norm.ppf((rankdata(w) - 0.5) / w.size)
        z = (z - z.mean()) / z.std()
        num += float((z[:-1] * z[1:]).sum())
        den += float((z * z).sum()) * (w.size - 1) / w.size
        pairs += w.size - 1
    if pairs == 0 or den <= 0:
        return 0.0, 0
    return float(np.clip(num / den, 0.0, 0.95)), pairs



GROUP_LINK = (1.0, 1.2, 2.5)
"""Two agents walk together if they appear within 1.0 s of each other, start
within 1.2 m and end within 2.5 m (:func:`fit_groups`)."""

MIN_GROUP_SPACING_M = 0.5
"""Floor of the fitted side-by-side spacing: two bodies (about 0.45 m
shoulder width) do not walk closer; a smaller median is duplicated tracks of
one person (Edinburgh's tracker: 0.23 m), not a group."""


def fit_groups(tracks: list[CrowdScenario], *, max_size: int = 6) -> tuple[tuple[float, ...], float, float]:
    """Group statistics of recordings: who walks with whom.

    Agents are linked when they appear, start and end together
    (:data:`GROUP_LINK`); a group is a connected component of links (agents
    present at a recording's first or last frame count too: only positions and
    times are compared).

    Args:
        tracks: Recordings (any fps, world metres).
        max_size: Largest group size kept (bigger ones count as this size).

    Returns:
        ``(group_size_probs, spacing_m, time_s)``: the law of the group size
        (per group, sizes 1..max_size, trailing zeros dropped), the median
        start distance between linked agents (at least
        :data:`MIN_GROUP_SPACING_M`), and the scale of the
        half-normal whose mean is their mean appearance delay.

    >>> a = CrowdScenario.from_arrays([0, 0, 1, 1, 2, 2], [0, 9, 0, 9, 0, 9],
    ...     [0.0, 9.0, 0.0, 9.0, 30.0, 39.0], [0.0, 0.0, 0.8, 0.8, 0.0, 0.0], fps=1.0)
    >>> probs, spacing, delay = fit_groups([a])
    >>> probs, round(spacing, 2), delay
    ((0.5, 0.5), 0.8, 0.0)
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    dt_max, ds_max, de_max = GROUP_LINK
    hist = np.zeros(max_size)
    dist: list[FloatArray] = []
    gaps: list[FloatArray] = []
    for tr in tracks:
        if tr.n_agents == 0:
            continue
        st, en = tr.agent_bounds
        t = tr.frame[st] / tr.fps
        s, e = tr.xy[st], tr.xy[en - 1]
        order = np.argsort(t, kind="stable")
        rows, cols = [], []
        for k, a in enumerate(order.tolist()):  # candidates appear within dt_max after a
            hi = int(np.searchsorted(t[order], t[a] + dt_max, side="left"))
            b = order[k + 1: hi]
            ok = (np.hypot(*(s[b] - s[a]).T) < ds_max) & (np.hypot(*(e[b] - e[a]).T) < de_max)
            rows += [a] * int(ok.sum())
            cols += b[ok].tolist()
        n = t.size
        if rows:
            r, c = np.asarray(rows), np.asarray(cols)
            dist.append(np.hypot(*(s[r] - s[c]).T))
            gaps.append(np.abs(t[r] - t[c]))
        g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        _, lab = connected_components(g, directed=False)
        size = np.minimum(np.bincount(lab), max_size)
        hist += np.bincount(size, minlength=max_size + 1)[1:]
    if hist.sum() == 0:
        return (1.0,), 0.75, 0.15
    probs = hist / hist.sum()
    last = int(np.flatnonzero(probs > 0)[-1])
    spacing = max(float(np.median(np.concatenate(dist))), MIN_GROUP_SPACING_M) if dist else 0.75
    delay = float(np.mean(np.concatenate(gaps))) / math.sqrt(2.0 / math.pi) if gaps else 0.15
    return tuple(float(p) for p in probs[: last + 1]), spacing, delay


def population_template(hists: FloatArray, groups: IntArray) -> FloatArray:
    """The weighted W1 median of count histograms: P for a map of unknown crowd size.

    Minimises ``sum_r w_r W1(P, h_r) / mu_r`` (the relative count EMD, the
    benchmark's Pop. metric, summed over the recordings ``r`` with mean count
    ``mu_r``) with ``w_r = 1 / (recordings of r's map)``, so every map weighs
    the same. In 1-D ``W1(P, h) = sum_x |F_P(x) - F_h(x)|``, so the minimiser's
    CDF is, at every count ``x``, the weighted median of the recordings' CDFs
    (weights ``w_r / mu_r``); a pointwise median of non-decreasing functions is
    non-decreasing, hence a CDF. Unlike the pooled histogram (the mixture,
    what a cross-entropy fit approaches) it is the distribution of a *typical*
    recording, not a blend of a quiet and a packed one.

    Args:
        hists: (R, K) count histograms (each sums to 1).
        groups: (R,) map id of each recording.

    Returns:
        (K,) probabilities.

    >>> h = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    >>> population_template(h, np.array([0, 1, 2])).tolist()  # relative weights 1, 1/2, 1/3
    [0.0, 1.0, 0.0, 0.0]
    """
    h = np.asarray(hists, dtype=np.float64)
    g = np.asarray(groups)
    if h.ndim != 2 or h.shape[0] != g.shape[0] or h.shape[0] == 0:
        raise ValueError(f"need (R, K) histograms and (R,) groups, got {h.shape} and {g.shape}")
    h = h / h.sum(axis=1, keepdims=True)
    mu = np.maximum(h @ np.arange(h.shape[1]), 0.1)
    _, inv, n_in = np.unique(g, return_inverse=True, return_counts=True)
    w = 1.0 / (n_in[inv] * mu)
    cdf = np.cumsum(h, axis=1)
    order = np.argsort(cdf, axis=0, kind="stable")  # (R, K): recordings sorted by F_r(x), per x
    cw = np.cumsum(w[order], axis=0)
    pick = np.argmax(cw >= 0.5 * cw[-1], axis=0)  # the lower weighted median
    med = np.take_along_axis(cdf, np.take_along_axis(order, pick[None], axis=0), axis=0)[0]
    med = np.maximum.accumulate(np.clip(med, 0.0, 1.0))
    med[-1] = 1.0
    return np.diff(med, prepend=0.0)
