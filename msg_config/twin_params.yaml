# Parameters of the `twin` node:
#   ros2 run floating_bridge_twin twin --ros-args --params-file msg_config/twin_params.yaml
#   floating-bridge-twin twin --ros-args --params-file msg_config/twin_params.yaml
# An integer given for a double (rate_hz: 100) is taken as the double, with one info line.
# `config` (scenario YAML, default msg_config/reference_50t.yaml of the package) is
# read-only after start; set it here or with -p config:=/path/scenario.yaml.
# Names, defaults, units and ranges come from floating_bridge_twin/runtime/params.py
# (test/test_contract.py holds this file to it); `ros2 param describe /twin <name>` shows
# each range and unit.
twin:
  ros__parameters:
    rate_hz: 100.0               # Hz, timer rate (poses, displacements), (0, 1000]
    markers_hz: 10.0             # Hz, bridge/markers and periodic bridge/wave_warning, (0, 100]
    record_path: ''              # MCAP file to record to; '' = no recording (read-only)
    record_overwrite: false      # replace an existing record_path (read-only)
    record_dir: ''               # directory recordings must stay under; '' = record_path's own (read-only)
    record_max_bytes: 0          # bytes, rotate to <stem>_001.mcap ... past this size; 0 = no limit (read-only)
    record_max_duration_s: 0.0   # s, rotate when a file spans this much log time; 0 = no limit (read-only)
    input_depth: 1000            # messages, keep-last depth of the vehicle input subscriptions (read-only)
    advice_process: true         # speed advice in a child process (wall clock only; read-only)
    input_bag: ''                # '' = inputs from topics; a path = inputs from this bag (read-only)
    vehicle_mass: 50000.0        # kg, used until a vehicle/mass message arrives
    warn_accumulation_m: 0.05    # m, accumulation ahead of the vehicle raising WARN
    error_accumulation_m: 0.15   # m, ... raising ERROR (must be > warn)
    lookahead_m: 30.0            # m, window ahead of the vehicle
    stale_after_s: 2.0           # s, input age reported as stale on diagnostics
    frame_id: bridge             # frame of every published message and marker; one per bridge (read-only)
    foxglove_port: 0             # TCP port of the Foxglove live view (WebSocket); 0 = off (read-only)
    foxglove_host: 127.0.0.1     # address it listens on; 127.0.0.1 = this machine only (read-only)
    rerun_connect: ''            # rerun viewer URL for a live view, e.g. rerun+http://127.0.0.1:9876/proxy; '' = off (read-only)
    use_sim_time: false          # true: follow /clock (e.g. from `play`)
