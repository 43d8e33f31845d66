# SLAM settings for an odometry that is better over one step than a scan match is, as the visual
# odometry is here: `sojourn slam run LOG --config visual_odometry`,
# or under a slam plugin's `slam:` param; `sojourn experiment table` runs the visual odometry's rows
# with it (`--odometry-config`).
#
# By default a matched scan's step goes into the pose graph as the match alone: the wheels' heading
# drifts with their slip in one direction (on the figure-eight −0.06°/s on average, 18° over the
# drive: bench/odometry_errors.py), and a factor that treats that drift as noise drags every match with it (LiDAR + odometer
# 0.057 → 2.18 m over the five seeds). A visual odometry's errors over a step are a few hundredths of
# a degree and do not add up so (0.065° rms per second against the truth, mean −0.007°), so its
# step goes in beside the match's, weighed by `pose_graph.odometry_*_sigma` against the match's own
# σ (Cartographer's odometry constraints in its optimisation problem): where a 90° depth scan among
# rocks pins the heading poorly, the odometry holds it. Over the
# seeds table's five recordings (docs/results.md): RGB-D + visual odometry 0.306 → 0.133 m,
# LiDAR + visual odometry 0.047 → 0.040 m.
pose_graph:
  odometry_beside_matches: true
