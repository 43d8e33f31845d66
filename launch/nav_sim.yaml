# The rover in a rock field for autonomous navigation, without a SLAM (the including file picks
# one: navigate.yaml on LiDAR + visual odometry, navigate_lidar.yaml on LiDAR + wheel odometry):
# the simulator in lockstep (every sensor sample taken, every command waited for), the LiDAR, the
# depth camera, the wheel odometry, the controller, the autonomy (nav_stack.yaml) and the recorder.
# Nothing of the navigation reads the simulator's ground truth: it steers by map → base_link on TF.
name: nav_sim
namespace: rover
clock: sim
include:
  - file: nav_stack.yaml          # hazard map, planner, navigator
    args: {speed: "${speed}", turn_rate: "${turn_rate}", waypoints: "${waypoints}", area: "${area}",
           exit_after_waypoints: "${exit_after_waypoints}", timeout_s: "${timeout_s}"}
args:
  world: plugins/mars_world/worlds/nav_moderate.yaml
  out: runs/navigate/navigate.mcap
  speed: 0.2                      # m/s cruise (4× the thesis's 0.05, as the demo's fast profile)
  turn_rate: 0.5                  # rad/s, driving and on the spot
  waypoints: []                   # [{x, y, yaw}, ...] in map (the rover starts at its origin, facing +x)
  exit_after_waypoints: false
  area: [-30, -30, 30, 30]        # goals outside are refused (the nav worlds' 60 × 60 m rock field)
  timeout_s: 0                    # per goal; 0: 60 s + 4 × the straight distance at the cruise speed
  step: 0.002                     # physics step, s (the figure-eight's 0.001 gives the same drive to the
                                  # millimetre on these worlds, at half the speed)
  # DART's contact backend: Bullet's cost grows far less with the number of rock meshes than ODE's
  # (the figure-eight's): 1.6× the default world's step on nav_moderate against ODE's 3.1×.
  detector: bullet
  start_x: 0                      # the rover's start in the world (the map's origin), m
  start_y: 0
  start_yaw: 0                    # rad
  depth_hz: 2
  wait_for: [lidar, depth_camera, navigator]
  # Everything but the depth clouds (the cost map made from them is recorded) and the hazard map's
  # raw layers (5.8 MB a message: add hazard/layers to record them for plots).
  record: [clock, ground_truth, joint_states, imu, tf, tf_static, odom, cmd_vel, drive, scan, stereo/odom, fused/odom,
           collisions, costmap, plan, plan_result, plan_request, goal, nav/**, "slam/**", log]
plugins:
  - name: sim
    plugin: sim
    clock: wall
    params:
      real_time_factor: 0
      step_s: "${step}"
      collision_detector: "${detector}"
      lockstep: true
      lockstep_wait_for: "${wait_for}"
      world: "${world}"
      start_x: "${start_x}"
      start_y: "${start_y}"
      start_yaw: "${start_yaw}"
      encoder_ticks: 1024
      slip: {mean: 0.03, sigma: 0.01, correlation_m: 2.0, slope_gain: 0.3, turn_gain: 0.05, seed: 1}
      imu: {enabled: true, seed: 1}   # a navigation-grade IMU at base_link (the odometry's heading)
  - name: tf
    plugin: tf
  - name: lidar
    plugin: lidar
    params: {world: "${world}"}
  - name: depth_camera
    plugin: depth_camera
    # The hazard map needs the points, not the image; 320 × 180 is a point per 1.7 cm at 4 m.
    params: {world: "${world}", rate_hz: "${depth_hz}", width: 320, height: 180, publish_depth: false}
  - name: controller
    plugin: rover_controller
  - name: odometry
    plugin: wheel_odometry
    # The figure-eight's 1.5 % calibration error; the heading from the gyro: turning on the spot
    # scrubs the wheels, whose difference misses 5–10 % of every turn. Roll and pitch from the
    # accelerometer on TF, so the hazard map measures slopes from level, not from the rover's stance.
    params: {radius_scale: 1.015, heading: gyro, tilt: true}
  - name: recorder
    plugin: recorder
    params: {output: "${out}", topics: "${record}"}
