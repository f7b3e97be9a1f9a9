# Topic contract of the `twin` node (relative names; namespace with -r __ns:=/ns).
# Tools outside the project drive the node through these: keep names and types stable.
# qos: reliability / durability / history depth.
inputs:
  vehicle/speed:
    type: std_msgs/msg/Float64
    unit: m/s (along the bridge axis)
    qos: {reliability: reliable, durability: volatile, depth: 50}
  vehicle/position:
    type: geometry_msgs/msg/PointStamped
    unit: m (point.x along the deck from the left end; frame_id 'bridge'; header.stamp = measurement time)
    qos: {reliability: reliable, durability: volatile, depth: 50}
  vehicle/mass:
    type: std_msgs/msg/Float64
    unit: kg (> 0; otherwise the vehicle_mass parameter)
    qos: {reliability: reliable, durability: volatile, depth: 50}
  /clock:
    type: rosgraph_msgs/msg/Clock
    unit: s (only with use_sim_time; published by `play`)
outputs:
  bridge/pontoon_poses:
    type: geometry_msgs/msg/PoseArray
    unit: m, quaternion (frame 'bridge'; one pose per pontoon, position = pontoon centroid, rotation about y by theta_k)
    rate: rate_hz
    qos: {reliability: reliable, durability: volatile, depth: 10}
  bridge/node_displacements:
    type: std_msgs/msg/Float64MultiArray
    unit: m (nodes 0..N, above the unloaded equilibrium, up positive; layout dim 'node')
    rate: rate_hz
    qos: {reliability: reliable, durability: volatile, depth: 10}
  bridge/markers:
    type: visualization_msgs/msg/MarkerArray
    unit: m (ns 'pontoons' CUBE per pontoon, 'water' LINE_STRIP at z = 0, 'vehicle' CUBE)
    rate: markers_hz
    qos: {reliability: reliable, durability: volatile, depth: 10}
  bridge/wave_warning:
    type: diagnostic_msgs/msg/DiagnosticArray
    unit: keys carry units (accumulation_m, accumulation_x_m, deck_grade_percent, ...)
    rate: markers_hz and on every level change
    qos: {reliability: reliable, durability: transient_local, depth: 1}
  bridge/advised_speed:
    type: std_msgs/msg/Float64
    unit: m/s (highest speed, down to 1 m/s, predicted over 3 s to keep the uplift ahead below warn_accumulation_m; predict.SpeedAdvisor)
    rate: with bridge/wave_warning
    qos: {reliability: reliable, durability: volatile, depth: 10}
  diagnostics:
    type: diagnostic_msgs/msg/DiagnosticArray
    unit: node health (step_time_us, overruns, dropped_steps, input ages s, rejected inputs)
    rate: 1 Hz
    qos: {reliability: reliable, durability: volatile, depth: 10}
