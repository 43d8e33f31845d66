# The rover in DART on flat Martian ground, driven by cmd_vel, with wheel odometry.
#   sojourn launch launch/drive.yaml
#   sojourn topic pub rover/cmd_vel Twist '{linear: {x: 0.05}, angular: {z: 0.05}}' -r 10
name: drive
namespace: rover
clock: sim                      # every plugin follows the simulator's clock ...
args:
  rtf: 1.0                      # real-time factor; 0 = as fast as possible
  out: runs/drive/drive.mcap
plugins:
  - name: sim
    plugin: sim
    clock: wall                 # ... which itself runs on wall time
    params: {real_time_factor: "${rtf}"}
  - name: tf
    plugin: tf
  - name: controller
    plugin: rover_controller
  - name: odometry
    plugin: wheel_odometry
  - name: recorder
    plugin: recorder
    params: {output: "${out}"}
