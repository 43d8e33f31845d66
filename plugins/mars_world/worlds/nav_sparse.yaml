# A navigation test world, sparse: a 60 × 60 m field of rocks after the size-frequency model of
# Golombek & Rapp (1997) for a total rock cover k = 0.05, with a crater and a steep-sided mesa in
# the way and a clear start. nav_sparse, nav_moderate and nav_dense share the seed, so their relief,
# crater and mesa are the same and only the rocks differ. Every field is optional; the defaults of
# sojourn.plugins.mars_world.world.WorldConfig apply. Ground truth for scoring: mars_world/truth.py.
# Units: metres, m/s², degrees. Frame: x east, y north, z up; the rover starts at the origin facing +x.
#
# The model expects 179 rocks of 0.35–5 m here, covering 0.92 % of the field; this seed
# makes 171. A DART step of the rover costs 1.3 × the default world's with ODE contacts
# (1.1 × with Bullet): ODE pays per collision mesh, one per rock here; export_urdf(...,
# collision_tile_m=10) merges them into 10 m tiles for collision, as fast as the default world
# (the simulator does not ask for that yet).

seed: 21                      # the same seed gives the same meshes, bit for bit
gravity: [0, 0, -3.71]        # Mars (thesis eq. 6.8)
friction: 1.0                 # wheel-soil μ (thesis §6.3.1: an ideal soil)

ground:
  size: [120, 120]            # centred on the origin
  relief_m: 0.12              # smooth bumps, never beyond ±relief_m outside the features
  relief_wavelength_m: 12     # size of the largest bumps (two finer octaves are added)
  fine_cell_m: 0.25           # grid step over the rock field, the features and the margin ...
  coarse_cell_m: 10           # ... and elsewhere (the ground is 164k triangles)
  fine_margin_m: 5
  features:                   # added to the bumps
    # A bowl 12 m across and 1.2 m deep with a 0.3 m rim: the inner wall reaches
    # atan(3 × (1.2 + 0.3) / 6) = 37° just inside the crest; the ejecta flank outside stays under 17°.
    - {kind: crater, center: [15, 12], radius_m: 6.0, depth_m: 1.2, rim_height_m: 0.3, rim_width_m: 3.0}
    # A plateau 8 × 4 m on top, 1.5 m high, its flanks at 30° all round (2.6 m of run).
    - {kind: mesa, center: [-16, -14], top: [8, 4], yaw_deg: 30, height_m: 1.5, flank_deg: 30}

rock_field:
  center: [0, 0]
  size: [60, 60]
  rocks: []                   # no hand-written classes: the size-frequency law alone
  size_frequency:             # diameters from F_k(D) = k·exp(−q(k)·D), q(k) = 1.79 + 0.152/k
    model: golombek
    k: 0.05                   # fraction of the ground covered by rocks of any size
    d_min_m: 0.35             # smaller rocks are not made (their tops would stand under 0.2 m)
    d_max_m: 5.0
    lod_m: [0.6, 1.5]         # below 0.6 m: 80 triangles, below 1.5 m: 320, larger: 1280
  ring: {count: 0}            # no wall of big rocks round the field ...
  overhangs: {count: 0}       # ... and no slabs to pass under
  min_gap_m: 0.1              # least distance between two rocks' footprints (circles round them)
  flatten: [0.4, 0.7]         # height / diameter
  roughness: 0.2              # radial surface noise, fraction of the radius
  bury: 0.2                   # fraction of a rock's height sunk into the ground

# Keep-out areas no rock reaches into: circle {center, radius}, box {center, size},
# corridor {points: [[x, y], ...], width}, figure8 {center, loop_separation, loop_radius, width}.
clear:
  - {shape: circle, center: [0, 0], radius: 2.0}      # the start pose
