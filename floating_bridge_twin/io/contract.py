"""The topic contract of the twin: every topic's name, message type, QoS and frame, in one place.

Plain data (no rclpy): :mod:`floating_bridge_twin.ros.qos` turns a :class:`Qos` into an
rclpy ``QoSProfile``; ``msg_config/topics.yaml`` and the README's topic table are
generated from here (``python -m floating_bridge_twin.io.contract --yaml`` /
``--readme``) and ``test/test_contract.py`` holds both equal to it. Names are relative
ROS names (``--ros-args -r __ns:=/bridge1`` namespaces them), except ``/clock``.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

__all__ = ['FRAME_ID', 'INPUT_DEPTH', 'OUTPUT_DEPTH', 'Qos', 'Topic', 'TOPICS', 'INPUTS',
           'OUTPUTS', 'VEHICLE_INPUTS', 'TOPIC_TYPES', 'TOPIC_SPEED', 'TOPIC_POSITION',
           'TOPIC_MASS', 'TOPIC_CLOCK', 'TOPIC_POSES', 'TOPIC_DISP', 'TOPIC_MARKERS',
           'TOPIC_WARNING', 'TOPIC_ADVISED', 'TOPIC_DIAG', 'TOPIC_VEHICLES', 'VEHICLES_FIELDS',
           'TOPIC_CONVOY_ADVISED', 'TOPIC_DISP_STD', 'DIAGNOSTICS_KEYS', 'WARNING_KEYS',
           'MARKER_NAMESPACES', 'LAYOUT_DIMS',
           'Service', 'SERVICES', 'SERVICE_RESET', 'SERVICE_GET_STATE', 'SERVICE_CHANGE_STATE',
           'topics_yaml', 'readme_table', 'services_table']
__all__ += ['TOPIC_IMU', 'TOPIC_GNSS', 'SENSOR_INPUTS', 'SENSOR_TYPES', 'SENSOR_QOS',
            'SENSOR_QOS_PARAMETER', 'IMU_FRAME_PREFIX', 'imu_frame_id']

#: ``header.frame_id`` of every stamped message of the contract (x along the bridge axis
#: from its left end, y across, z up; m).
FRAME_ID = 'bridge'
#: Default keep-last depth of the vehicle input subscriptions (messages; the node's
#: ``input_depth`` parameter): 1 s of inputs at 1 kHz (benchmarks/README.md, bench_load.py).
INPUT_DEPTH = 1000
#: Keep-last depth of the volatile outputs (messages).
OUTPUT_DEPTH = 10


@dataclass(frozen=True)
class Qos:
    """A QoS profile in plain words: reliability ``reliable`` | ``best_effort``,
    durability ``volatile`` | ``transient_local``, history ``keep_last``, depth (messages)."""

    depth: int
    reliability: str = 'reliable'
    durability: str = 'volatile'
    history: str = 'keep_last'


@dataclass(frozen=True)
class Topic:
    """One topic: relative name, message type, direction seen from the twin (``in`` /
    ``out``), QoS, ``header.frame_id`` ('' = the message has no header frame), rate and
    units / meaning (for humans)."""

    name: str
    type: str
    direction: str
    qos: Qos
    frame_id: str
    rate: str
    meaning: str


_IN = Qos(INPUT_DEPTH)
_OUT = Qos(OUTPUT_DEPTH)

TOPIC_SPEED = 'vehicle/speed'
TOPIC_POSITION = 'vehicle/position'
TOPIC_MASS = 'vehicle/mass'
TOPIC_VEHICLES = 'convoy/vehicles'
TOPIC_CONVOY_ADVISED = 'convoy/advised_speeds'
#: Columns of a ``vehicles`` row.
VEHICLES_FIELDS = ('id', 'x_m', 'speed_m_s', 'mass_kg')
TOPIC_CLOCK = '/clock'
TOPIC_IMU = 'bridge/pontoon_imu'
TOPIC_GNSS = 'bridge/pontoon_gnss'
#: ``header.frame_id`` of an IMU message is this prefix and the pontoon index (0-based).
IMU_FRAME_PREFIX = 'pontoon_'
#: The parameter (``sensors`` section of the parameters file) that picks the QoS of the
#: sensor subscriptions: a key of :data:`SENSOR_QOS`.
SENSOR_QOS_PARAMETER = 'sensors.qos'
#: The sensor subscriptions' QoS by ``sensors.qos``: reliable (the default, as the vehicle
#: inputs) or ``sensor_data`` (rclpy's qos_profile_sensor_data: best effort, depth 5), so
#: both reliable and best-effort publishers are heard.
SENSOR_QOS = {'reliable': Qos(INPUT_DEPTH), 'sensor_data': Qos(5, reliability='best_effort')}
TOPIC_POSES = 'bridge/pontoon_poses'
TOPIC_DISP = 'bridge/node_displacements'
TOPIC_DISP_STD = 'bridge/node_displacement_std'
TOPIC_MARKERS = 'bridge/markers'
TOPIC_WARNING = 'bridge/wave_warning'
TOPIC_ADVISED = 'bridge/advised_speed'
TOPIC_DIAG = 'diagnostics'

INPUTS = (
    Topic(TOPIC_SPEED, 'std_msgs/msg/Float64', 'in', _IN, '', 'any',
          'm/s along the bridge axis'),
    Topic(TOPIC_POSITION, 'geometry_msgs/msg/PointStamped', 'in', _IN, FRAME_ID, 'any',
          '`point.x` m along the deck from the left end, `header.stamp` = measurement time; '
          'between fixes the twin advances the vehicle with the last speed'),
    Topic(TOPIC_MASS, 'std_msgs/msg/Float64', 'in', _IN, '', 'any',
          'kg (> 0); otherwise the `vehicle_mass` parameter'),
    Topic(TOPIC_VEHICLES, 'std_msgs/msg/Float64MultiArray', 'in', _IN, '', 'any',
          'a convoy: K rows of (`id`, `x_m` m along the deck, `speed_m_s` m/s, `mass_kg` kg), '
          "row-major, layout dims 'vehicle' (K) and 'field' (4); taken at its arrival; each "
          'vehicle is advanced with its speed until the next message; the lead (largest x) '
          'is the twin\'s own vehicle unless `vehicle/position` is live, then all rows are '
          'the others; dropped after `stale_after_s`'),
    Topic(TOPIC_IMU, 'sensor_msgs/msg/Imu', 'in', SENSOR_QOS['reliable'],
          IMU_FRAME_PREFIX + '<k>', '`sensors.rate_hz`',
          'one message per IMU and reading, on pontoon k (0-based) at its centroid; '
          '`linear_acceleration` m/s^2 in the pontoon frame, gravity included as an '
          'accelerometer reports it (at rest +9.81 along the pontoon\'s up axis), '
          '`angular_velocity` rad/s (pitch rate about y); planar model: '
          '`linear_acceleration.y`, `angular_velocity.x`/`.z` are 0; no orientation '
          '(`orientation_covariance[0]` = -1, REP 145); covariances from the noise; '
          '`header.stamp` = measurement time'),
    Topic(TOPIC_GNSS, 'geometry_msgs/msg/PointStamped', 'in', SENSOR_QOS['reliable'],
          FRAME_ID, '`sensors.gnss_rate_hz`',
          'optional: the antenna on the deck above the centroid of a pontoon of '
          '`sensors.gnss_pontoons`: `point.z` m its height above the still water, '
          '`point.x` m its abscissa (mid-pontoon: pontoon k = floor(x / l)), `point.y` 0; '
          '`header.stamp` = measurement time'),
    Topic(TOPIC_CLOCK, 'rosgraph_msgs/msg/Clock', 'in', _OUT, '', 'publisher',
          'only with `use_sim_time` (published by `play`; the twin subscribes through '
          "rclpy's time source, best effort, depth 1)"),
)
OUTPUTS = (
    Topic(TOPIC_POSES, 'geometry_msgs/msg/PoseArray', 'out', _OUT, FRAME_ID, 'rate_hz',
          'one pose per pontoon (centroid, rotation about y by theta_k), m'),
    Topic(TOPIC_DISP, 'std_msgs/msg/Float64MultiArray', 'out', _OUT, '', 'rate_hz',
          "m above the unloaded equilibrium, nodes 0..N, up positive; layout dim 'node'; "
          'with pontoon sensors (the `sensors` section) the ensemble\'s posterior mean, as '
          'are the poses, markers and wave warning'),
    Topic(TOPIC_DISP_STD, 'std_msgs/msg/Float64MultiArray', 'out', _OUT, '',
          'rate_hz, with pontoon sensors',
          "m: the ensemble's spread (standard deviation) of the node displacements, nodes "
          "0..N, layout dim 'node' as bridge/node_displacements; published only while a "
          'posterior is used (pontoon sensors assimilated)'),
    Topic(TOPIC_MARKERS, 'visualization_msgs/msg/MarkerArray', 'out', _OUT, FRAME_ID,
          'markers_hz', "ns 'pontoons' (a box per pontoon), 'water' (line at z = 0), "
          "'vehicle'; m"),
    Topic(TOPIC_WARNING, 'diagnostic_msgs/msg/DiagnosticArray', 'out',
          Qos(1, durability='transient_local'), FRAME_ID,
          'markers_hz and on every level change',
          'level OK/WARN/ERROR/STALE from the crossing class (normal OK, caution and risk '
          'WARN, halt ERROR), message (why), key/values with units in their names: the '
          'detector\'s `level`, `accumulation_m`, `accumulation_x_m`, `accumulation_node`, '
          '`accumulation_ahead_m`, `deck_grade_percent`, '
          '`pontoons_emerged`, `pontoons_awash`, `hinges_at_stops`, `vehicle_x_m`, '
          '`lookahead_m`, `max_grade_ahead_percent`, `wave_speed_ratio`; the crossing class '
          '`crossing_class`, `class_quantity`, `accumulation_level`, `dynamic_excess_ahead_m`, '
          '`max_grade_percent`, '
          '`min_freeboard_m`, `min_keel_depth_m`, `hinge_impact_rad_s`, `static_table_ready`, '
          '`doctrine_spacing_m`, `vehicles`; the speed advice `advice_available`, '
          '`advised_speed_m_s`, `predicted_accumulation_m`, `predicted_at_advised_m`, '
          '`prediction_horizon_s`, `advice_floor_m_s`, `advice_feasible`, `advice_class`, '
          '`advice_reason`, `advice_age_s`; with a live convoy: '
          '`convoy_spacing_m` (its smallest front-to-front gap), `convoy_advice_available`, '
          'then `convoy_column_speed_m_s`, `convoy_min_spacing_m` (the smallest spacing '
          'that keeps the column normal at the column speed; nan: none tried does), '
          '`convoy_spacing_class` (the class at the column\'s own spacing), '
          '`convoy_advice_reason`; with pontoon sensors: `probability_exceed_warn` (the '
          'fraction of ensemble members whose uplift ahead reaches `warn_accumulation_m`), '
          '`mass_estimate_kg`, `mass_std_kg` (the vehicle mass estimated from the sensors; '
          'nan while no posterior is used), `posterior_used`; when STALE, `stale_inputs` '
          '(the topics) and `assessed_level` (the level the detector assessed); '
          'transient-local: a late subscriber gets the current one'),
    Topic(TOPIC_ADVISED, 'std_msgs/msg/Float64', 'out', _OUT, '',
          'with bridge/wave_warning, once computed',
          'm/s: the highest speed, down to a floor of 1 m/s, predicted over 3 s to keep the '
          'crossing class normal; nothing is published before the first advice'),
    Topic(TOPIC_CONVOY_ADVISED, 'std_msgs/msg/Float64MultiArray', 'out', _OUT, '',
          'with bridge/wave_warning, once computed',
          "m/s per vehicle of `convoy/vehicles`, in its rows' order (layout dim 'vehicle'): "
          'the highest speed whose full-step crossing of that mass stays normal '
          '(floating_bridge_twin/runtime/convoy_advice.py, computed once per column '
          'composition in a child '
          'process); the column drives at the smallest'),
    Topic(TOPIC_DIAG, 'diagnostic_msgs/msg/DiagnosticArray', 'out', _OUT, FRAME_ID, '1 Hz',
          '`<node>: node health`: `step_time_us`, `tick_time_max_us`, `tick_time_p50_us` / '
          '`tick_time_p99_us` (last 1000 ticks), `ticks`, `steps`, `sim_time_s`, `overruns` '
          '(ticks longer than the period, plus ticks that dropped steps), `dropped_steps`, '
          '`dropped_s`, `late_ticks` (ticks that ended more than a period behind the clock), '
          '`lag_ms` / `max_lag_ms`, `clock_jumps_back`, `resets`; per vehicle input '
          '`<topic>_age_s` (s since its last message) and `<topic>_rejected`, by reason '
          '`<topic>_rejected_<reason>`, `last_rejection`; `numerical_errors`, '
          '`last_numerical_error`; `advice_process` (off, running, stopped), '
          '`advice_completed`, `advice_errors`, `last_advice_error`; recording state '
          '`recording` (path), `recording_files`, `recording_queue`, `recording_dropped`, '
          '`recording_failed`; with pontoon sensors: `sensor_fusion` (off, waiting, running '
          'inline / in a process), `sensor_members`, `sensor_forecast_water` (the water the '
          'members step), `imu_received`, `gnss_received`, `sensor_messages_rejected`, '
          '`sensor_rejected_<reason>`, `last_sensor_rejection`, '
          '`sensor_messages_late_in_filter`, `sensor_messages_dropped_behind`, '
          '`posterior_lag_s`, `assimilation_busy_s`, `sensor_analysis_every` (the filter '
          'analyses every so many readings now: more than configured while it catches up '
          'a backlog), `sensor_catch_up` (analyses the catch-up left out so far), '
          '`sensor_fusion_reason` (why it is off), '
          '`nis`, `nis_dof`, `nis_per_dof` (normalised innovation squared of the last '
          'analysis, and over all), `analyses`, `mass_estimate_kg`, `mass_std_kg`, '
          '`sensors_excluded` (stale, dead, gated). After the reset service, '
          '`<node>: reset`: `resets`, `t_s`, `steps`, `vehicle_x_m`, `clock_ns`; after a '
          'numerical error, `<node>: numerical health` (ERROR, the state that failed; the '
          'twin restarts): `t_s`, `steps`, `vehicle_x_m`, `vehicle_speed_m_s`, '
          '`vehicle_mass_kg`, `q`, `dq`; a model the filter refuses: one ERROR '
          '`<node>: sensor fusion` with `sensor_fusion` (off) and `reason`, then open loop'),
)
TOPICS = {t.name: t for t in INPUTS + OUTPUTS}

#: The key/values of each status the node publishes on ``diagnostics``, by its task (the
#: status is named ``<node name>: <task>``); ``<topic>`` stands for a vehicle input
#: (``vehicle/speed`` ...), ``<reason>`` for a rejection reason; units in the keys.
#: ``test/test_contract.py`` holds these equal to the keys the publishing code builds
#: and to the keys the topic's meaning names.
DIAGNOSTICS_KEYS = {
    'node health': (
        '<topic>_age_s', '<topic>_rejected', 'step_time_us', 'tick_time_max_us',
        'tick_time_p50_us', 'tick_time_p99_us', 'ticks', 'overruns', 'dropped_steps',
        'late_ticks', 'lag_ms', 'max_lag_ms', 'steps', 'sim_time_s', 'dropped_s',
        'numerical_errors', 'clock_jumps_back', 'resets', '<topic>_rejected_<reason>',
        'last_rejection', 'last_numerical_error', 'recording', 'recording_files',
        'recording_queue', 'recording_dropped', 'advice_process', 'advice_completed',
        'advice_errors', 'last_advice_error', 'recording_failed',
        # with pontoon sensors (runtime/sensor_fusion.py)
        'sensor_fusion', 'sensor_members', 'imu_received', 'gnss_received',
        'sensor_messages_rejected', 'sensor_messages_late_in_filter',
        'sensor_messages_dropped_behind', 'posterior_lag_s', 'assimilation_busy_s',
        'sensor_forecast_water', 'sensor_rejected_<reason>', 'sensor_fusion_reason', 'nis',
        'nis_dof', 'nis_per_dof', 'analyses', 'mass_estimate_kg', 'mass_std_kg',
        'sensors_excluded', 'last_sensor_rejection', 'sensor_analysis_every',
        'sensor_catch_up'),
    'reset': ('resets', 't_s', 'steps', 'vehicle_x_m', 'clock_ns'),
    'numerical health': ('t_s', 'steps', 'vehicle_x_m', 'vehicle_speed_m_s', 'vehicle_mass_kg',
                         'q', 'dq'),
    'sensor fusion': ('sensor_fusion', 'reason'),
}
#: The key/values of the wave warning (``bridge/wave_warning``): the detector's, the
#: crossing class's, the speed advice's, a live convoy's, the sensors' posterior's, and
#: when STALE ``stale_inputs`` / ``assessed_level``; units in the keys.
WARNING_KEYS = (
    'level', 'accumulation_m', 'accumulation_x_m', 'accumulation_node', 'accumulation_ahead_m',
    'deck_grade_percent', 'hinges_at_stops', 'pontoons_emerged', 'pontoons_awash',
    'vehicle_x_m', 'lookahead_m', 'max_grade_ahead_percent', 'wave_speed_ratio',
    'advised_speed_m_s', 'stale_inputs', 'assessed_level',
    # the crossing class (runtime/crossing_monitor.py)
    'crossing_class', 'class_quantity', 'accumulation_level', 'dynamic_excess_ahead_m',
    'max_grade_percent', 'min_freeboard_m', 'min_keel_depth_m', 'hinge_impact_rad_s',
    'static_table_ready', 'doctrine_spacing_m', 'vehicles',
    # the speed advice (runtime/advisor.py)
    'advice_available', 'advice_feasible', 'advice_age_s', 'predicted_accumulation_m',
    'predicted_at_advised_m', 'prediction_horizon_s', 'advice_floor_m_s', 'advice_class',
    'advice_reason',
    # a live convoy (runtime/convoy_advice.py)
    'convoy_spacing_m', 'convoy_advice_available', 'convoy_column_speed_m_s',
    'convoy_min_spacing_m', 'convoy_spacing_class', 'convoy_advice_reason',
    # pontoon sensors (runtime/sensor_fusion.py)
    'probability_exceed_warn', 'mass_estimate_kg', 'mass_std_kg', 'posterior_used')
#: ``ns`` of the markers on ``bridge/markers``.
MARKER_NAMESPACES = ('pontoons', 'water', 'vehicle')
#: The layout dimension label of each Float64MultiArray output.
LAYOUT_DIMS = {TOPIC_DISP: 'node', TOPIC_DISP_STD: 'node', TOPIC_CONVOY_ADVISED: 'vehicle'}



@dataclass(frozen=True)
class Service:
    """One service of the node: name (``~/`` = under the node's name: ``/twin/reset``,
    ``/<ns>/twin/reset``), type, which node offers it (``both`` or ``managed``) and meaning."""

    name: str
    type: str
    node: str
    meaning: str


SERVICE_RESET = '~/reset'
SERVICE_GET_STATE = '~/get_state'
SERVICE_CHANGE_STATE = '~/change_state'
SERVICES = (
    Service(SERVICE_RESET, 'std_srvs/srv/Trigger', 'both',
            'restart the twin from its unloaded equilibrium with no vehicle (an input bag '
            'plays again from its start); the recording, counters and parameters stay; '
            'published and recorded on `diagnostics` as `<node>: reset`; refused while not '
            'configured'),
    Service(SERVICE_GET_STATE, 'lifecycle_msgs/srv/GetState', 'managed',
            'the lifecycle state (unconfigured, inactive, active, finalized)'),
    Service(SERVICE_CHANGE_STATE, 'lifecycle_msgs/srv/ChangeState', 'managed',
            'a transition: configure, activate, deactivate, cleanup, shutdown '
            '(`floating-bridge-twin lifecycle set`)'),
    Service('~/get_available_states', 'lifecycle_msgs/srv/GetAvailableStates', 'managed',
            'every state of the lifecycle'),
    Service('~/get_available_transitions', 'lifecycle_msgs/srv/GetAvailableTransitions',
            'managed', 'the transitions possible from the current state'),
    Service('~/get_transition_graph', 'lifecycle_msgs/srv/GetAvailableTransitions',
            'managed', 'every transition of the lifecycle'),
)
#: The vehicle inputs (also the topics of a vehicle bag), in this order.
VEHICLE_INPUTS = (TOPIC_SPEED, TOPIC_POSITION, TOPIC_MASS)
#: Message type of each vehicle input.
TOPIC_TYPES = {name: TOPICS[name].type for name in VEHICLE_INPUTS}
#: The pontoon-sensor inputs (optional; the ``sensors`` section of the parameters file).
SENSOR_INPUTS = (TOPIC_IMU, TOPIC_GNSS)
#: Message type of each sensor input.
SENSOR_TYPES = {name: TOPICS[name].type for name in SENSOR_INPUTS}


def imu_frame_id(pontoon: int) -> str:
    """``header.frame_id`` of the IMU on pontoon k (0-based): ``pontoon_<k>``."""
    return f'{IMU_FRAME_PREFIX}{int(pontoon)}'


def topics_yaml() -> str:
    """``msg_config/topics.yaml``: the contract as YAML (generated, not read by the code)."""
    lines = ['# Generated from floating_bridge_twin/io/contract.py by',
             '#   python -m floating_bridge_twin.io.contract --yaml > msg_config/topics.yaml',
             '# Do not edit: test/test_contract.py holds this file equal to the contract.',
             '# Topic contract of the `twin` node (relative names; namespace with '
             '-r __ns:=/ns).',
             f'frame_id: {FRAME_ID}',
             f'input_depth_default: {INPUT_DEPTH}']
    for section, topics in (('inputs', INPUTS), ('outputs', OUTPUTS)):
        lines.append(f'{section}:')
        for t in topics:
            q = t.qos
            lines += [f'  {t.name}:',
                      f'    type: {t.type}',
                      f"    frame_id: '{t.frame_id}'",
                      f'    rate: {_yaml_str(t.rate)}',
                      f'    meaning: {_yaml_str(t.meaning)}',
                      f'    qos: {{reliability: {q.reliability}, durability: {q.durability}, '
                      f'history: {q.history}, depth: {q.depth}}}']
    lines.append('services:')
    for v in SERVICES:
        lines += [f"  '{v.name}':", f'    type: {v.type}', f'    node: {v.node}',
                  f'    meaning: {_yaml_str(v.meaning)}']
    return '\n'.join(lines) + '\n'


def _yaml_str(s: str) -> str:
    return "'" + s.replace("'", "''") + "'"


def _qos_text(t: Topic) -> str:
    q = t.qos
    if t.name in SENSOR_INPUTS:
        return ('set by `' + SENSOR_QOS_PARAMETER + '`: ' + ' or '.join(
            f"`{k}` ({v.reliability.replace('_', ' ')}, {v.durability.replace('_', '-')}, "
            f'depth {v.depth})' for k, v in SENSOR_QOS.items()))
    depth = ('depth `input_depth` (default ' + str(q.depth) + ')'
             if t.name in VEHICLE_INPUTS else f'depth {q.depth}')
    return f"{q.reliability.replace('_', ' ')}, {q.durability.replace('_', '-')}, {depth}"


def readme_table() -> str:
    """The README's topic table (markdown), generated from the contract."""
    rows = ['| topic | type | direction | frame | rate | units and meaning | QoS |',
            '|---|---|---|---|---|---|---|']
    for t in INPUTS + OUTPUTS:
        pkg, _, name = t.type.split('/')
        rows.append(f'| `{t.name}` | {pkg}/{name} | {t.direction} | '
                    f"{'`' + t.frame_id + '`' if t.frame_id else '-'} | {t.rate} | "
                    f'{t.meaning} | {_qos_text(t)} |')
    return '\n'.join(rows) + '\n'


def services_table() -> str:
    """The README's service table (markdown), generated from the contract."""
    rows = ['| service | type | node | meaning |', '|---|---|---|---|']
    for v in SERVICES:
        pkg, _, name = v.type.split('/')
        rows.append(f'| `{v.name}` | {pkg}/{name} | {v.node} | {v.meaning} |')
    return '\n'.join(rows) + '\n'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m floating_bridge_twin.io.contract',
                                 description='print the topic contract')
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument('--yaml', action='store_true', help='msg_config/topics.yaml')
    g.add_argument('--readme', action='store_true', help="the README's topic table")
    g.add_argument('--services', action='store_true', help="the README's service table")
    args = ap.parse_args(argv)
    sys.stdout.write(topics_yaml() if args.yaml else services_table() if args.services
                     else readme_table())
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
