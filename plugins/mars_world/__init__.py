"""The simulated Martian surface: a seeded rock field as triangle meshes for physics and sensors,
and its ground truth for scoring navigation (``truth``)."""

from sojourn.plugins.mars_world.truth import (
    RockFootprints, WorldTruth, clearance_at, obstacle_grid, rock_footprints, segment_blocked,
)
from sojourn.plugins.mars_world.world import (
    DEFAULT_WORLD, Crater, Mesa, Mesh, SizeFrequency, WorldConfig, WorldError, build_meshes, clear_distance,
    export_obj, export_urdf, height_at, load_world, raycasting_scene,
)

__all__ = ["DEFAULT_WORLD", "Crater", "Mesa", "Mesh", "RockFootprints", "SizeFrequency", "WorldConfig", "WorldError",
           "WorldTruth", "build_meshes", "clear_distance", "clearance_at", "export_obj", "export_urdf", "height_at",
           "load_world", "obstacle_grid", "raycasting_scene", "rock_footprints", "segment_blocked"]
