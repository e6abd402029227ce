"""A scene's spatial layout predicted by the layout net, with the trained camera's own settings applied."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from crowdes.emitter._config import EmitterConfig
from crowdes.emitter._features import cell_areas, scene_extent_m, scene_input_maps
from crowdes.emitter._layout import Layout, camera_settings, scene_fingerprint
from crowdes.errors import SceneError
from crowdes.models.layout import LayoutNet
from crowdes.navmesh import NavMesh
from crowdes.scene import Scene

__all__ = ["predict_layout"]


def predict_layout(layout_net: LayoutNet, scene: Scene, config: EmitterConfig, *, device: Any,
                   navmesh: NavMesh | None = None) -> Layout:
    """The :class:`Layout` of ``scene``: M_A, M_P and P from ``layout_net`` (on ``device``), the scene's
    navmesh (built from ``scene.walkable`` unless given), and the settings ``config`` holds for the scene's
    camera (proposal power, opening target, start density, recent P; :func:`camera_settings`).

    Raises:
        SceneError: the scene has no walkable area.
    """
    r = layout_net.config.resolution
    maps_in = scene_input_maps(scene, r)
    areas = cell_areas(scene, r)
    walk_m2 = float((areas * maps_in[0]).sum())
    if walk_m2 <= 0:
        raise SceneError(f"scene {scene.name or ''!s} has no walkable area")
    scal = LayoutNet.scene_scalars(walk_m2, float(areas.sum()))[None].to(device)
    x = torch.from_numpy(maps_in.astype(np.float32))[None].to(device)
    with torch.no_grad():
        maps, logp = layout_net(x, scal)
    m = torch.sigmoid(maps[0]).cpu().numpy().astype(np.float64)
    probs = logp[0].exp().cpu().numpy().astype(np.float64)
    if navmesh is None:
        assert scene.walkable is not None  # checked by scene_input_maps
        navmesh = NavMesh.from_mask(scene.walkable, homography=scene.homography)
    ext = scene_extent_m(scene)
    power, target, density, recent = camera_settings(scene_fingerprint(maps_in, ext), config)
    probs = probs if recent is None else recent  # the camera's recent crowd level (seen_population)
    return Layout(
        scene_maps=maps_in, appearance=m[0], population_map=m[1], population_probs=probs / probs.sum(),
        cell_area_m2=areas, navmesh=navmesh, extent_m=ext, proposal_power=power, opening_target=target,
        start_density=density,
    )
