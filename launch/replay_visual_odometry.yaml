# A recorded figure-eight drive (launch/record_figure8.yaml) replayed through visual_odometry: the
# stereo pairs become Odometry of base_link in `visual_odom` on `stereo/odom`, recorded with the
# replayed clock, TF, the wheel odometry (`odom`) and the ground truth, so that wheel vs visual vs
# ground truth is one file (bench/visual_odometry.py --compare draws and scores it). The replay
# ends the run.
#
#   sojourn launch launch/replay_visual_odometry.yaml --arg in=runs/figure8/fast_lockstep.mcap
#   sojourn launch launch/replay_visual_odometry.yaml --arg rate=1     # at the recorded pace
#   .venv/bin/python bench/visual_odometry.py --compare runs/demo/visual_odometry.mcap
#
# The odometry needs the cameras at their schedule (2 Hz): record in lockstep (docs/launch.md,
# "Recording in lockstep"). runs/demo/figure8.mcap, recorded without it, has a pair every ~10 s,
# too far apart to track: 22 of its 32 pairs are rejected, and the estimate (5.7 m mean error) is
# no better than the wheel odometry's. In lockstep at 2 Hz: 0 of 578 rejected, 0.51 m mean error.
name: replay_visual_odometry
namespace: rover                # the recording's namespace
clock: sim                      # the replay drives the clock
bus: {listen: ["tcp/127.0.0.1:${port}"]}
args:
  port: 7447                    # another port lets it run beside a live run
  in: runs/demo/figure8.mcap
  out: runs/demo/visual_odometry.mcap
  rate: 2                       # × the recorded pace: 4 pairs a second of wall time at 2 Hz cameras
  fast: false                   # true outruns the odometry: the newest pairs win, older ones are dropped
plugins:
  - name: tf
    plugin: tf
  - name: visual_odometry
    plugin: visual_odometry
  - name: recorder
    plugin: recorder
    params:
      output: "${out}"
      topics: [tf, tf_static, odom, ground_truth, stereo/odom]   # not the images: 170 kB a pair
      queue: 20000
  - name: replay
    plugin: replay      # `sojourn replay` as a node
    clock: wall
    required: true              # the run ends when the recording has been replayed
    params:
      file: "${in}"
      fast: "${fast}"
      rate: "${rate}"
      topics: [rover/clock, rover/tf, rover/tf_static, rover/odom, rover/ground_truth,
               rover/left/image_raw, rover/right/image_raw, rover/left/camera_info, rover/right/camera_info]
      wait_for: [tf, visual_odometry, recorder]
      linger_s: 3
