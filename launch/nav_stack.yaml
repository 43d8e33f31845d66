# The autonomy on top of any rover that has a LiDAR scan (`scan`), a depth camera's points
# (`points`), an odometry on TF (odom → base_link) and a SLAM on TF (map → odom): the hazard map,
# the planner and the navigator. Include it in a launch file of yours (see navigate.yaml):
#
#   include:
#     - file: nav_stack.yaml
#       args: {speed: 0.2, waypoints: [{x: 12, y: 4}]}
#
# Goals: `sojourn nav goal X Y -n NS --wait`, a waypoint list here, or any PoseStamped on `goal`.
name: nav_stack
args:
  speed: 0.2                      # m/s cruise
  turn_rate: 0.5                  # rad/s, driving and on the spot
  waypoints: []                   # [{x, y, yaw}, ...] in map, driven in turn
  exit_after_waypoints: false     # end the run when the last waypoint has ended
  area: [-1000, -1000, 1000, 1000]   # operating area in map: goals outside are refused
  timeout_s: 0                    # per goal; 0: 60 s + 4 × the straight distance at the cruise speed
plugins:
  - name: hazard_map
    plugin: hazard_map            # points + scan, placed by map → base_link → cost map (and its layers)
    remap: {layers: hazard/layers}
  - name: planner
    plugin: planner               # plan_request + costmap → plan (Path) and plan_result
  - name: navigator
    plugin: navigator             # goal → plan_request; plan_result + scan + TF → cmd_vel, nav/status
    required: true                # with exit_after_waypoints, the run ends when the last one does
    params:
      controller: {speed: "${speed}", max_turn_rate: "${turn_rate}"}
      waypoints: "${waypoints}"
      exit_after_waypoints: "${exit_after_waypoints}"
      area: "${area}"
      timeout_s: "${timeout_s}"
      wait_for_nodes: [planner, hazard_map]   # a lockstep simulator starts when the navigator joins
