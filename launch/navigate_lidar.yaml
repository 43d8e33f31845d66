# Autonomous navigation as navigate.yaml, with the SLAM on LiDAR + wheel odometry and no stereo
# camera: the thesis's second combination (0.050 m on the figure-eight against LiDAR + visual
# odometry's 0.058), at about half the compute. `make demo` and bench/nav.py run this one.
#
#   sojourn launch launch/navigate_lidar.yaml --arg 'waypoints=[{x: 12, y: 4}]' --arg exit_after_waypoints=true
name: navigate_lidar
namespace: rover
clock: sim
bus: {listen: ["tcp/127.0.0.1:${port}"]}   # --arg port=7450: beside another run
sigint_timeout_s: 15              # the SLAM saves its map and the recorder closes its file on stop
include:
  - file: nav_sim.yaml
    args: {world: "${world}", out: "${out}", speed: "${speed}", turn_rate: "${turn_rate}",
           waypoints: "${waypoints}", exit_after_waypoints: "${exit_after_waypoints}", area: "${area}",
           timeout_s: "${timeout_s}", start_x: "${start_x}", start_y: "${start_y}", start_yaw: "${start_yaw}"}
args:
  port: 7447
  world: plugins/mars_world/worlds/nav_moderate.yaml
  out: runs/navigate/navigate.mcap
  maps: runs/navigate/slam
  speed: 0.2
  turn_rate: 0.5
  waypoints: []
  exit_after_waypoints: false
  area: [-30, -30, 30, 30]
  timeout_s: 0
  start_x: 0
  start_y: 0
  start_yaw: 0
plugins:
  - name: slam
    plugin: slam                  # LiDAR scan + odom → base_link on TF (the wheels and the gyro)
    params:
      save_to: "${maps}"
      # The odometry's heading is the gyro's (nav_sim.yaml): a few hundredths of a degree over a
      # run, where a 2D LiDAR at 0.29 m sees few rocks and a match among them wanders by degrees.
      # So each match is refined towards the odometry, holding the heading hard and the distance
      # (the wheels' slip and calibration, a few %) loosely; the search still corrects both.
      # The wheels' distance is a few % long (slip, a radius off): the scale is learnt from the
      # matches where the rocks pin the travel and shortens the steps where they do not.
      # A beam's last 0.2 m is not marked free: beams grazing a rock's flank would otherwise erode
      # it ahead of the rover and the matches come short (the mechanism: docs/plugins.md; offline on
      # two nav_moderate recordings the mean error at the goals went 0.369 → 0.255 and 0.326 → 0.341 m).
      slam: {local: {refine_towards: odometry, rotation_weight: 200, translation_weight: 5,
                     prior_distance_weight: 1.0},
             odometry_scale: {estimate: true, evidence: all_matches},
             submaps: {grid: {hit_margin: 0.2}}}
    remap: {map: slam/map, map_binary: slam/map_binary, pose: slam/pose, path: slam/path}
