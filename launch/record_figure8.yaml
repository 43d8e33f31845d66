# The figure-eight drive on the rock field, recorded: the rover follows the clear figure-eight
# corridor of the default world (plugins/path_follower/tracks/figure8.yaml) by pure pursuit at the
# thesis's 0.05 m/s and |ω| <= 0.05 rad/s, steering by the ground truth; every topic is recorded.
# The follower is required: when it has stopped at the end of the track the whole run ends.
#
#   sojourn launch launch/record_figure8.yaml                      # ~58 m: about 19 min of sim time
#   sojourn launch launch/record_figure8.yaml --arg rtf=0          # as fast as the physics can
#   # short/fast profile: 4× the speed and the turn rate (same 1 m turn radius), no pacing:
#   sojourn launch launch/record_figure8.yaml --arg rtf=0 --arg speed=0.2 --arg max_turn=0.2 \
#       --arg out=runs/figure8/fast.mcap
#   # lockstep: unpaced, but every sensor sample is taken, on its schedule (the sim waits for it):
#   sojourn launch launch/record_figure8.yaml --arg rtf=0 --arg lockstep=true
#   # steer by the wheel odometry's estimate instead of the ground truth, twice round:
#   sojourn launch launch/record_figure8.yaml --arg pose=odom --arg laps=2
name: record_figure8
namespace: rover
clock: sim                      # every plugin follows the simulator's clock ...
args:
  rtf: 1.0                      # real-time factor; 0 = as fast as possible
  lockstep: false               # true: the sim waits for each sensor sample (use with rtf=0)
  out: runs/figure8/figure8.mcap
  speed: 0.05                   # m/s
  max_turn: 0.05                # rad/s; keep speed/max_turn <= ~1 m (the loops' radius is 4 m)
  laps: 1
  pose: ground_truth            # or odom: steer by the wheel odometry
  world: default                # the packaged rock field, or a world YAML of yours
  camera_hz: 2                  # stereo camera rate (sim time)
  depth_hz: 2                   # depth camera rate (sim time)
  record: ["**"]                # what the recorder takes (key expressions in the namespace)
  seed: 0                       # the sensors' noise (LiDAR, depth camera, stereo pixels)
  slip_seed: 1                  # the wheels' slip: with `seed`, what `sojourn experiment table --seeds` varies
  step: 0.001                   # physics step, s; 0.002 drives the same figure-eight at half the cost
                                # (bench/sim.py's drive: odometry error 5.50 against 5.55 m, odometer
                                # 60.878 against 60.882 m), though not the same images to the bit
plugins:
  - name: sim
    plugin: sim
    clock: wall                 # ... which itself runs on wall time
    params:
      real_time_factor: "${rtf}"
      step_s: "${step}"
      lockstep: "${lockstep}"
      lockstep_wait_for: [lidar, depth_camera, stereo_camera, follower]   # in lockstep: started once these are up
      world: "${world}"
      # Martian encoders: 1024 ticks per turn and wheel slip that grows on slopes and in turns
      # (bench/sim.py: metres of odometry error over the figure-eight, like the thesis's 4.04 m).
      encoder_ticks: 1024
      slip: {mean: 0.03, sigma: 0.01, correlation_m: 2.0, slope_gain: 0.3, turn_gain: 0.05, seed: "${slip_seed}"}
  - name: tf
    plugin: tf
  - name: lidar
    plugin: lidar
    params: {world: "${world}", seed: "${seed}"}
  - name: depth_camera
    plugin: depth_camera
    params: {world: "${world}", rate_hz: "${depth_hz}", seed: "${seed}"}
  - name: stereo_camera
    plugin: stereo_camera
    params: {world: "${world}", rate_hz: "${camera_hz}", seed: "${seed}"}
  - name: controller
    plugin: rover_controller
  - name: odometry
    plugin: wheel_odometry
    # A 1.5 % wheel-radius calibration error; odom -> base_link on TF (REP-105). The ground truth
    # is world -> base_link_truth, which the sensors render from.
    params: {radius_scale: 1.015}
  - name: follower
    plugin: path_follower
    required: true              # the run ends when the track is done
    params: {speed: "${speed}", max_turn_rate: "${max_turn}", laps: "${laps}"}
    remap: {pose: "${pose}"}
  - name: recorder
    plugin: recorder
    params: {output: "${out}", topics: "${record}"}
