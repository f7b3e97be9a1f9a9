# Generated from floating_bridge_twin/io/contract.py by
#   python -m floating_bridge_twin.io.contract --yaml > msg_config/topics.yaml
# Do not edit: test/test_contract.py holds this file equal to the contract.
# Topic contract of the `twin` node (relative names; namespace with -r __ns:=/ns).
frame_id: bridge
input_depth_default: 1000
inputs:
  vehicle/speed:
    type: std_msgs/msg/Float64
    frame_id: ''
    rate: 'any'
    meaning: 'm/s along the bridge axis'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  vehicle/position:
    type: geometry_msgs/msg/PointStamped
    frame_id: 'bridge'
    rate: 'any'
    meaning: '`point.x` m along the deck from the left end, `header.stamp` = measurement time; between fixes the twin advances the vehicle with the last speed'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  vehicle/mass:
    type: std_msgs/msg/Float64
    frame_id: ''
    rate: 'any'
    meaning: 'kg (> 0); otherwise the `vehicle_mass` parameter'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  convoy/vehicles:
    type: std_msgs/msg/Float64MultiArray
    frame_id: ''
    rate: 'any'
    meaning: 'a convoy: K rows of (`id`, `x_m` m along the deck, `speed_m_s` m/s, `mass_kg` kg), row-major, layout dims ''vehicle'' (K) and ''field'' (4); taken at its arrival; each vehicle is advanced with its speed until the next message; the lead (largest x) is the twin''s own vehicle unless `vehicle/position` is live, then all rows are the others; dropped after `stale_after_s`'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  bridge/pontoon_imu:
    type: sensor_msgs/msg/Imu
    frame_id: 'pontoon_<k>'
    rate: '`sensors.rate_hz`'
    meaning: 'one message per IMU and reading, on pontoon k (0-based) at its centroid; `linear_acceleration` m/s^2 in the pontoon frame, gravity included as an accelerometer reports it (at rest +9.81 along the pontoon''s up axis), `angular_velocity` rad/s (pitch rate about y); planar model: `linear_acceleration.y`, `angular_velocity.x`/`.z` are 0; no orientation (`orientation_covariance[0]` = -1, REP 145); covariances from the noise; `header.stamp` = measurement time'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  bridge/pontoon_gnss:
    type: geometry_msgs/msg/PointStamped
    frame_id: 'bridge'
    rate: '`sensors.gnss_rate_hz`'
    meaning: 'optional: the antenna on the deck above the centroid of a pontoon of `sensors.gnss_pontoons`: `point.z` m its height above the still water, `point.x` m its abscissa (mid-pontoon: pontoon k = floor(x / l)), `point.y` 0; `header.stamp` = measurement time'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  /clock:
    type: rosgraph_msgs/msg/Clock
    frame_id: ''
    rate: 'publisher'
    meaning: 'only with `use_sim_time` (published by `play`; the twin subscribes through rclpy''s time source, best effort, depth 1)'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
outputs:
  bridge/pontoon_poses:
    type: geometry_msgs/msg/PoseArray
    frame_id: 'bridge'
    rate: 'rate_hz'
    meaning: 'one pose per pontoon (centroid, rotation about y by theta_k), m'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
  bridge/node_displacements:
    type: std_msgs/msg/Float64MultiArray
    frame_id: ''
    rate: 'rate_hz'
    meaning: 'm above the unloaded equilibrium, nodes 0..N, up positive; layout dim ''node''; with pontoon sensors (the `sensors` section) the ensemble''s posterior mean, as are the poses, markers and wave warning'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
  bridge/node_displacement_std:
    type: std_msgs/msg/Float64MultiArray
    frame_id: ''
    rate: 'rate_hz, with pontoon sensors'
    meaning: 'm: the ensemble''s spread (standard deviation) of the node displacements, nodes 0..N, layout dim ''node'' as bridge/node_displacements; published only while a posterior is used (pontoon sensors assimilated)'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
  bridge/markers:
    type: visualization_msgs/msg/MarkerArray
    frame_id: 'bridge'
    rate: 'markers_hz'
    meaning: 'ns ''pontoons'' (a box per pontoon), ''water'' (line at z = 0), ''vehicle''; m'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
  bridge/wave_warning:
    type: diagnostic_msgs/msg/DiagnosticArray
    frame_id: 'bridge'
    rate: 'markers_hz and on every level change'
    meaning: 'level OK/WARN/ERROR/STALE from the crossing class (normal OK, caution and risk WARN, halt ERROR), message (why), key/values with units in their names: the detector''s `level`, `accumulation_m`, `accumulation_x_m`, `accumulation_node`, `accumulation_ahead_m`, `deck_grade_percent`, `pontoons_emerged`, `pontoons_awash`, `hinges_at_stops`, `vehicle_x_m`, `lookahead_m`, `max_grade_ahead_percent`, `wave_speed_ratio`; the crossing class `crossing_class`, `class_quantity`, `accumulation_level`, `dynamic_excess_ahead_m`, `max_grade_percent`, `min_freeboard_m`, `min_keel_depth_m`, `hinge_impact_rad_s`, `static_table_ready`, `doctrine_spacing_m`, `vehicles`; the speed advice `advice_available`, `advised_speed_m_s`, `predicted_accumulation_m`, `predicted_at_advised_m`, `prediction_horizon_s`, `advice_floor_m_s`, `advice_feasible`, `advice_class`, `advice_reason`, `advice_age_s`; with a live convoy: `convoy_spacing_m` (its smallest front-to-front gap), `convoy_advice_available`, then `convoy_column_speed_m_s`, `convoy_min_spacing_m` (the smallest spacing that keeps the column normal at the column speed; nan: none tried does), `convoy_spacing_class` (the class at the column''s own spacing), `convoy_advice_reason`; with pontoon sensors: `probability_exceed_warn` (the fraction of ensemble members whose uplift ahead reaches `warn_accumulation_m`), `mass_estimate_kg`, `mass_std_kg` (the vehicle mass estimated from the sensors; nan while no posterior is used), `posterior_used`; when STALE, `stale_inputs` (the topics) and `assessed_level` (the level the detector assessed); transient-local: a late subscriber gets the current one'
    qos: {reliability: reliable, durability: transient_local, history: keep_last, depth: 1}
  bridge/advised_speed:
    type: std_msgs/msg/Float64
    frame_id: ''
    rate: 'with bridge/wave_warning, once computed'
    meaning: 'm/s: the highest speed, down to a floor of 1 m/s, predicted over 3 s to keep the crossing class normal; nothing is published before the first advice'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
  convoy/advised_speeds:
    type: std_msgs/msg/Float64MultiArray
    frame_id: ''
    rate: 'with bridge/wave_warning, once computed'
    meaning: 'm/s per vehicle of `convoy/vehicles`, in its rows'' order (layout dim ''vehicle''): the highest speed whose full-step crossing of that mass stays normal (floating_bridge_twin/runtime/convoy_advice.py, computed once per column composition in a child process); the column drives at the smallest'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
  diagnostics:
    type: diagnostic_msgs/msg/DiagnosticArray
    frame_id: 'bridge'
    rate: '1 Hz'
    meaning: '`<node>: node health`: `step_time_us`, `tick_time_max_us`, `tick_time_p50_us` / `tick_time_p99_us` (last 1000 ticks), `ticks`, `steps`, `sim_time_s`, `overruns` (ticks longer than the period, plus ticks that dropped steps), `dropped_steps`, `dropped_s`, `late_ticks` (ticks that ended more than a period behind the clock), `lag_ms` / `max_lag_ms`, `clock_jumps_back`, `resets`; per vehicle input `<topic>_age_s` (s since its last message) and `<topic>_rejected`, by reason `<topic>_rejected_<reason>`, `last_rejection`; `numerical_errors`, `last_numerical_error`; `advice_process` (off, running, stopped), `advice_completed`, `advice_errors`, `last_advice_error`; recording state `recording` (path), `recording_files`, `recording_queue`, `recording_dropped`, `recording_failed`; with pontoon sensors: `sensor_fusion` (off, waiting, running inline / in a process), `sensor_members`, `sensor_forecast_water` (the water the members step), `imu_received`, `gnss_received`, `sensor_messages_rejected`, `sensor_rejected_<reason>`, `last_sensor_rejection`, `sensor_messages_late_in_filter`, `sensor_messages_dropped_behind`, `posterior_lag_s`, `assimilation_busy_s`, `sensor_analysis_every` (the filter analyses every so many readings now: more than configured while it catches up a backlog), `sensor_catch_up` (analyses the catch-up left out so far), `sensor_fusion_reason` (why it is off), `nis`, `nis_dof`, `nis_per_dof` (normalised innovation squared of the last analysis, and over all), `analyses`, `mass_estimate_kg`, `mass_std_kg`, `sensors_excluded` (stale, dead, gated). After the reset service, `<node>: reset`: `resets`, `t_s`, `steps`, `vehicle_x_m`, `clock_ns`; after a numerical error, `<node>: numerical health` (ERROR, the state that failed; the twin restarts): `t_s`, `steps`, `vehicle_x_m`, `vehicle_speed_m_s`, `vehicle_mass_kg`, `q`, `dq`; a model the filter refuses: one ERROR `<node>: sensor fusion` with `sensor_fusion` (off) and `reason`, then open loop'
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
services:
  '~/reset':
    type: std_srvs/srv/Trigger
    node: both
    meaning: 'restart the twin from its unloaded equilibrium with no vehicle (an input bag plays again from its start); the recording, counters and parameters stay; published and recorded on `diagnostics` as `<node>: reset`; refused while not configured'
  '~/get_state':
    type: lifecycle_msgs/srv/GetState
    node: managed
    meaning: 'the lifecycle state (unconfigured, inactive, active, finalized)'
  '~/change_state':
    type: lifecycle_msgs/srv/ChangeState
    node: managed
    meaning: 'a transition: configure, activate, deactivate, cleanup, shutdown (`floating-bridge-twin lifecycle set`)'
  '~/get_available_states':
    type: lifecycle_msgs/srv/GetAvailableStates
    node: managed
    meaning: 'every state of the lifecycle'
  '~/get_available_transitions':
    type: lifecycle_msgs/srv/GetAvailableTransitions
    node: managed
    meaning: 'the transitions possible from the current state'
  '~/get_transition_graph':
    type: lifecycle_msgs/srv/GetAvailableTransitions
    node: managed
    meaning: 'every transition of the lifecycle'
