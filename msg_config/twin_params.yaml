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
    ensemble_members: 32         # members of the ensemble Kalman filter (with a sensors section), [2, 1024] (read-only)
    sensor_catch_up: true        # thin the filter's analyses while it is behind its data (read-only)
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
    # Pontoon sensors (README "Pontoon sensors"; floating_bridge_twin/analysis/estimation/
    # sensors.py checks every key). Leave the whole section out for a twin without sensors.
    # IMU at each listed pontoon's centroid (bridge/pontoon_imu, frame_id pontoon_<k>);
    # GNSS deck height of the pontoons in gnss_pontoons (bridge/pontoon_gnss; add e.g.
    # gnss_pontoons: [7]). Noise and bias values are standard deviations.
    sensors:
      imu_pontoons: [0, 4, 7, 10, 14]  # 0-based pontoon indices
      rate_hz: 100.0                 # Hz, IMU rate, (0, 10000]
      gnss_rate_hz: 10.0             # Hz, GNSS rate, (0, 10000]
      accel_noise_m_s2: 0.02         # m/s^2, accelerometer white noise per axis
      gyro_noise_rad_s: 0.002        # rad/s, gyro white noise
      gnss_noise_m: 0.02             # m, GNSS height white noise
      accel_bias_m_s2: 0.0           # m/s^2, constant (turn-on) bias per sensor and axis
      gyro_bias_rad_s: 0.0           # rad/s, constant bias per gyro
      gnss_bias_m: 0.0               # m, constant bias per receiver
      dropout_probability: 0.0       # 1, chance a reading is lost, [0, 0.99]
      timestamp_jitter_s: 0.0005     # s, error of header.stamp about the sample time, [0, 1]
      qos: reliable                  # subscriptions: reliable | sensor_data (best effort)
