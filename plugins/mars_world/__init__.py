"""The simulated Martian surface: a seeded rock field as triangle meshes for physics and sensors."""

from sojourn.plugins.mars_world.world import (
    DEFAULT_WORLD, Mesh, WorldConfig, WorldError, build_meshes, clear_distance, export_obj, export_urdf,
    height_at, load_world, raycasting_scene,
)

__all__ = ["DEFAULT_WORLD", "Mesh", "WorldConfig", "WorldError", "build_meshes", "clear_distance", "export_obj",
           "export_urdf", "height_at", "load_world", "raycasting_scene"]
