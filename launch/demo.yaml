# The example graph: a simulated laser robot, the TF service, a consumer that needs TF,
# and a recorder. Run it with `sojourn launch launch/demo.yaml --for 10`.
name: demo
namespace: demo
args:
  rate: 10
  out: runs/demo/demo.mcap
plugins:
  - name: tf
    plugin: tf
  - name: scanner
    plugin: synthetic_scan
    params: {rate_hz: "${rate}", beams: 720}
  - name: monitor
    plugin: scan_monitor
    params: {target_frame: odom, warn_below_m: 0.3}
  - name: recorder
    plugin: recorder
    params: {output: "${out}"}
