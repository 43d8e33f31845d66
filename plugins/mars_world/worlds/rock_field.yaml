# The default Martian world (thesis §6.3): a 200 × 200 m ground and a 30 × 25 m rock field.
# Every field is optional; the defaults of sojourn.plugins.mars_world.world.WorldConfig apply.
# Units: metres, m/s². Frame: x east, y north, z up; the rover starts at the origin facing +x.

seed: 7                       # the same seed gives the same meshes, bit for bit
gravity: [0, 0, -3.71]        # Mars (thesis eq. 6.8)
friction: 1.0                 # wheel-soil μ (thesis §6.3.1: an ideal soil)

ground:
  size: [200, 200]            # centred on the origin
  relief_m: 0.15              # smooth bumps, never beyond ±relief_m
  relief_wavelength_m: 12     # size of the largest bumps (two finer octaves are added)
  fine_cell_m: 0.25           # grid step over the rock field and its margin ...
  coarse_cell_m: 10           # ... and elsewhere (keeps the ground mesh near 40k triangles)
  fine_margin_m: 5

rock_field:
  center: [0, 0]
  size: [30, 25]
  rocks:                      # scattered inside the ring, in this order
    - {name: large,  count: 4,  size_m: 5.0}
    - {name: medium, count: 20, size_m: 2.0}
    - {name: small,  count: 60, size_m: 0.5, subdivisions: 2}   # 320 triangles each (1280 at 3)
  ring: {count: 18, size_m: 4.0}          # larger rocks round the field's edge
  overhangs: {count: 2, slab: [4.5, 1.8, 0.5], pillar_m: 1.4}   # slabs on two rocks, in the ring
  min_gap_m: 0.3              # least distance between two rocks' footprints
  flatten: [0.4, 0.7]         # height / width
  roughness: 0.2              # radial surface noise, fraction of the radius
  bury: 0.2                   # fraction of a rock's height sunk into the ground

# Keep-out areas no rock reaches into: circle {center, radius}, box {center, size},
# corridor {points: [[x, y], ...], width}, figure8 {center, loop_separation, loop_radius, width}.
clear:
  - {shape: circle, center: [0, 0], radius: 2.0}      # the start pose
  # The figure-eight track: loops of radius 4 m round (±7, 0), straights crossing at the origin.
  - {shape: figure8, center: [0, 0], loop_separation: 14, loop_radius: 4, width: 3.0}
