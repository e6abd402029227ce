"""Navigation meshes: walkable mask -> polygons -> triangles -> exact shortest paths.

``from crowdes.navmesh import NavMesh``. Pure numpy / scipy / shapely /
scikit-image / trimesh / numba (no torch). See ``docs/navmesh.md``.
"""

from crowdes.navmesh._mesh import NavMesh

__all__ = ["NavMesh"]
