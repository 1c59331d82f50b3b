"""Human `use` contact maps (ContactDB): data layer of the contact stage.

Public API:

- ``load_object_maps(object_name, contact_data=None) -> ContactMaps``
  (`contacthandover.contacts.maps`): every participant's map of an object on its 64^3 grid,
  real ContactDB files when ``contact_data`` names a folder of them, the synthetic stand-in
  otherwise; cached under ``assets.cache_dir() / "contact_maps"``.
  ``ContactMaps``: ``labels`` (P, 64, 64, 64) uint8 (0 no contact, 1 contact, 2 ignore:
  off-surface or unobserved), ``participants`` (P,), ``frame`` (`voxelgrid.GridFrame`,
  ``T_frame_grid`` = ``T_obj_grid``: mesh-file frame <- grid, voxel centres at
  (ijk + 0.5) * voxel_size_m), ``solid``/``surface`` (64^3 bool), ``contact_source``
  ("synthetic" | "contactdb"). To place labels in the world: ``T_world_grid = T_world_obj @
  maps.T_obj_grid`` (``maps.frame.reframed(T_world_obj)``).
- ``voxelize_mesh(mesh) -> VoxelizedMesh(solid, surface, frame)``
  (`contacthandover.contacts.voxelize`): framed by `voxelgrid.frame_cube` on the mesh
  vertices, exactly perception's rule.
- Real formats and processing: `contacthandover.contacts.data` (`read_contact_ply`,
  `read_contact_npy`, `contactdb_sigmoid`, `values_to_labels`, `scan_contact_data`).
- Synthetic generator and its grasp table ``use_grasps.yaml``:
  `contacthandover.contacts.synthetic`.
"""

from contacthandover.contacts.maps import ContactMaps, load_object_maps
from contacthandover.contacts.voxelize import VoxelizedMesh, voxelize_mesh

__all__ = ["ContactMaps", "VoxelizedMesh", "load_object_maps", "voxelize_mesh"]
