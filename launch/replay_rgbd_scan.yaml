# A recorded figure-eight drive (launch/record_figure8.yaml, or `make demo`'s) replayed through
# pointcloud_to_scan: the depth camera's clouds become 2D scans (`rgbd_scan`, LaserScan in
# base_link) and their down-sampled clouds (`obstacles`), recorded with the replayed clock, TF,
# odometry, ground truth and LiDAR scan (not the raw clouds: 2 MB each), so
# that the SLAM can take either scan from one file. The replay ends the run.
#
#   sojourn launch launch/replay_rgbd_scan.yaml                          # runs/demo/figure8.mcap
#   sojourn launch launch/replay_rgbd_scan.yaml --arg in=runs/figure8/fast.mcap \
#       --arg out=runs/figure8/fast_rgbd_scan.mcap
#   sojourn launch launch/replay_rgbd_scan.yaml --arg rate=1            # at the recorded pace
#   sojourn launch launch/replay_rgbd_scan.yaml --arg port=7450         # beside a live run on 7447
#   sojourn info runs/demo/rgbd_scan.mcap
name: replay_rgbd_scan
namespace: rover                # the recording's namespace
clock: sim                      # the replay drives the clock
bus: {listen: ["tcp/127.0.0.1:${port}"]}
args:
  port: 7447                    # another port lets it run beside a live run
  in: runs/demo/figure8.mcap
  out: runs/demo/rgbd_scan.mcap
  rate: 5                       # × the recorded pace: the recorder writes ~3000 messages/s here,
                                # fast: true outruns it (what is queued at the end is lost)
  fast: false
plugins:
  - name: rgbd_scan
    plugin: pointcloud_to_scan
    params: {publish_cloud: true}
  - name: recorder
    plugin: recorder
    params:
      output: "${out}"
      topics: [tf, tf_static, odom, ground_truth, scan, rgbd_scan, obstacles]   # replay makes the clock
      queue: 20000              # bursts outpace the writer for a while; keep everything
  - name: replay
    plugin: replay
    clock: wall
    required: true              # the run ends when the recording has been replayed
    params:
      file: "${in}"
      fast: "${fast}"
      rate: "${rate}"
      topics: [rover/clock, rover/tf, rover/tf_static, rover/odom, rover/ground_truth, rover/scan, rover/points]
      wait_for: [rgbd_scan, recorder]
      linger_s: 3
