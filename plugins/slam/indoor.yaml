# SLAM settings for buildings (walls, corridors, doorways): `sojourn slam run LOG --config indoor`
# (or this file's path), or under a slam plugin's `slam:` param in a launch file.
#
# Each match's last step is made against the lines through the submap's own returns instead of
# the blurred grid, whose ridge leans towards a wall's observed side (plugins/slam/lines.py). The
# odometry's distance scale is then learnt from those matches (odometry_scale's default evidence).
# On the office loop of bench/slam_bending.py (0.3°/m heading drift, 3 % long odometry, 5 seeds):
# start-frame error 0.179 → 0.023 m, walls' largest deviation from a line over 30 m 0.030 → 0.014 m
# (2026-12-23; a line match taken at a fifth of the scan's points on lines, lines.py's min_matched).
local:
  refine_with: lines
