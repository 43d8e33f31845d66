# The whole mission: the figure-eight through the rock field with every sensor on, the visual
# odometry and the RGB-D scan made live, and the SLAM on LiDAR + visual odometry mapping as the
# rover drives. Everything is recorded, the camera images, depth images and point clouds among it
# (protobuf with lz4 chunks: about 1 GB for the fast profile; `--arg "record=[...]"` keeps less).
# On stop the SLAM saves its map (map_server PGM + YAML, PNG) and trajectory into `maps`.
#
#   sojourn launch launch/mission.yaml                               # the thesis's profile (slow)
#   sojourn launch launch/mission.yaml --arg speed=0.2 --arg max_turn=0.2 --arg out=runs/m.mcap
name: mission
namespace: rover
clock: sim
bus: {listen: ["tcp/127.0.0.1:${port}"]}   # --arg port=7450: beside another run
sigint_timeout_s: 15              # the SLAM saves its map and the recorder closes its file on stop
args:
  port: 7447
  out: runs/mission/mission.mcap
  maps: runs/mission/slam
  speed: 0.05
  max_turn: 0.05
  camera_hz: 2
  depth_hz: 1
  step: 0.001                     # physics step, s (0.002: half the physics, see record_figure8.yaml)
  # What the recorder takes (key expressions in the namespace). The experiments read the RGB-D scan
  # and the visual odometry made live; without the clouds and images (the list below) the file is
  # about 1 % of the size: [clock, ground_truth, joint_states, tf, tf_static, odom, cmd_vel, drive,
  # scan, rgbd_scan, stereo/odom, "**/camera_info", camera_info, path, "slam/**", log]
  record: ["**"]
  seed: 0                         # the sensors' noise; slip_seed the wheels' slip (record_figure8.yaml)
  slip_seed: 1
include:
  - file: record_figure8.yaml
    args: {rtf: 0, lockstep: true, out: "${out}", speed: "${speed}", max_turn: "${max_turn}",
           camera_hz: "${camera_hz}", depth_hz: "${depth_hz}", record: "${record}", step: "${step}",
           seed: "${seed}", slip_seed: "${slip_seed}"}
plugins:
  - name: visual_odometry
    plugin: visual_odometry          # stereo/odom in its own frame, visual_odom
  - name: rgbd_scan
    plugin: pointcloud_to_scan       # points -> rgbd_scan (base_link)
  - name: slam
    plugin: slam
    # The prior is the visual odometry's topic; map -> odom goes on TF to the wheels' odom, the
    # parent of base_link there, so the tree is map -> odom -> base_link (REP-105).
    params:
      odometry: topic
      odom_frame: visual_odom
      tf_odom_frame: odom
      save_to: "${maps}"
      # The visual odometry's step goes in beside each match's (plugins/slam/visual_odometry.yaml,
      # what `sojourn experiment table` runs its rows with): its heading errs by hundredths of a
      # degree a second and not one way, as the wheels' does (docs/results.md).
      slam: {pose_graph: {odometry_beside_matches: true}}
    # scan: the LiDAR's (rover/scan); its outputs under slam/ (the follower's plan is on `path`)
    remap: {odom: stereo/odom, map: slam/map, map_binary: slam/map_binary, pose: slam/pose, path: slam/path}
