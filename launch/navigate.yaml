# Autonomous navigation through a rock field: the rover drives itself to goals on its own estimate.
# The whole stack: sensors (LiDAR, depth camera, stereo camera, wheel encoders, IMU), the visual
# odometry, the SLAM on LiDAR with the gyro's heading and the visual odometry's distance as its
# prior (odometry_fusion; map → odom on TF), the hazard map, the planner and
# the navigator (nav_sim.yaml, nav_stack.yaml), in lockstep, recorded. The navigation reads the
# rover's pose from TF's map → base_link, never the simulator's ground truth.
#
#   sojourn launch launch/navigate.yaml                         # waits for goals:
#   sojourn nav goal 14 3 -n rover --wait                      #   (in another terminal)
#   sojourn launch launch/navigate.yaml --arg 'waypoints=[{x: 12, y: 4}, {x: 20, y: -6}]' \
#       --arg exit_after_waypoints=true                        # drives them in turn, then ends the run
#   sojourn launch launch/navigate.yaml --arg world=plugins/mars_world/worlds/nav_dense.yaml
name: navigate
namespace: rover
clock: sim
bus: {listen: ["tcp/127.0.0.1:${port}"]}   # --arg port=7450: beside another run
sigint_timeout_s: 15              # the SLAM saves its map and the recorder closes its file on stop
include:
  - file: nav_sim.yaml
    args: {world: "${world}", out: "${out}", speed: "${speed}", turn_rate: "${turn_rate}",
           waypoints: "${waypoints}", exit_after_waypoints: "${exit_after_waypoints}", area: "${area}",
           timeout_s: "${timeout_s}", start_x: "${start_x}", start_y: "${start_y}", start_yaw: "${start_yaw}",
           wait_for: [lidar, depth_camera, stereo_camera, navigator]}
args:
  port: 7447
  world: plugins/mars_world/worlds/nav_moderate.yaml
  out: runs/navigate/navigate.mcap
  maps: runs/navigate/slam
  speed: 0.2
  turn_rate: 0.5
  waypoints: []                   # [{x, y, yaw}, ...] in map (the rover starts at its origin, facing +x)
  exit_after_waypoints: false
  area: [-30, -30, 30, 30]
  timeout_s: 0
  start_x: 0
  start_y: 0
  start_yaw: 0
  camera_hz: 2
plugins:
  - name: stereo_camera
    plugin: stereo_camera
    params: {world: "${world}", rate_hz: "${camera_hz}"}
  - name: visual_odometry
    plugin: visual_odometry
    # The SLAM's distance is this odometry's: each pair measured against a keyframe a pair or two old
    # (a keyframe keeps fewer than 120 of its ~200 inliers after a pair or two: on the benchmark's
    # drives 99 % of the pairs became keyframes), with 7-px KLT windows. Tracked from a keyframe over
    # several pairs, the ground's texture stretches as the rover nears it and a square window's track
    # lags, shortening the distance; the smaller window stretches less. On a nav_moderate drive
    # rendered with three pixel-noise seeds (bench/vo_nav.py; docs/navigation.md), the gyro heading
    # with this distance came 0.054 m from the truth at the goals on average, 0.129 m with the
    # defaults (11 px, min_tracked 50: the figure-eight's setting).
    params: {vo: {tracking: {window_px: 7}, stereo: {window_px: 7}, keyframes: {min_tracked: 120}}}
  - name: odometry_fusion
    plugin: odometry_fusion
    # The SLAM's prior: the heading of the gyro odometry (a few hundredths of a degree over a run)
    # with the distance of the visual odometry (the ground's texture, slip or not), where the wheels
    # run a few % long and the visual odometry's heading bends by its pairs' small errors.
    remap: {heading: odom, translation: stereo/odom, odom: fused/odom}
  - name: slam
    plugin: slam
    # map → odom goes to the wheels' odom on TF (REP-105), the parent of base_link there. As in
    # navigate_lidar.yaml each match is refined towards the prior, holding its heading hard and, with
    # the visual odometry's distance in it, the distance as hard (translation_weight 100): the prior
    # alone came closer to the truth at the goals than the SLAM at 20 did (offline on the 2026-12-21
    # bench recordings: 0.155 / 0.087 / 0.139 m against 0.168 / 0.102 / 0.174 m; at 50–300 0.142–0.144
    # / 0.093 / 0.149–0.150, a plateau; docs/navigation.md), as a 2D scan's rocks, cut at other heights
    # as the ground tilts, move a match by decimetres; no scale to learn. No loop
    # closures: with this prior (0.03–0.23 m off at nav_moderate's goals) the closures a 2D LiDAR
    # finds among low rocks bent the estimate (offline on the same recording: 0.405 m mean at the
    # goals with them, 0.108 m without; docs/navigation.md).
    params:
      odometry: topic
      odom_frame: fused_odom
      tf_odom_frame: odom
      save_to: "${maps}"
      slam: {local: {refine_towards: odometry, rotation_weight: 200, translation_weight: 100,
                     prior_distance_weight: 1.0},
             loop_closure: {enabled: false},
             submaps: {grid: {hit_margin: 0.2}}}
    remap: {odom: fused/odom, map: slam/map, map_binary: slam/map_binary, pose: slam/pose, path: slam/path}
