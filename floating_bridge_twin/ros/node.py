"""The ``twin`` node: the rclpy shell around :class:`~floating_bridge_twin.runtime.twin.Twin`.

It declares the parameters (``runtime/params.py``: ranges in the descriptors; checks in
the on-set callback, side effects in the post-set callback), subscribes to the vehicle
inputs with the QoS of the topic contract (``io/contract.py``; relative names, depth
``input_depth``) or, with ``input_bag``, lets the twin read them from a bag by node-clock
time, and on a timer at ``rate_hz`` passes the node clock's time (``use_sim_time``
works: the clock is ``self.get_clock()``) to the twin and converts (``ros/convert.py``)
and publishes what the twin returns. Clock catch-up, input checks, the detector, the
speed advice, health and recording are the twin's (``runtime/``); topics and their
meaning are in the contract and the README.

The node's life is four steps, :meth:`TwinNode.configure_twin` (model, twin, publishers,
subscriptions, recording, live views), :meth:`~TwinNode.activate_twin` (the timer),
:meth:`~TwinNode.deactivate_twin` and :meth:`~TwinNode.cleanup_twin`: the plain node
(the default) runs the first two in its constructor; the managed node
(:mod:`floating_bridge_twin.ros.lifecycle`, ``twin --managed``) runs each on its
lifecycle transition; :mod:`floating_bridge_twin.ros.run_node` runs either in the ``twin``
process. Services (``~/reset``): :mod:`floating_bridge_twin.ros.services`.
Statuses are named ``<node name>: <task>`` with ``hardware_id`` = ``frame_id``.
"""

from __future__ import annotations

import gc
import math
import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64, Float64MultiArray
from visualization_msgs.msg import MarkerArray

from floating_bridge_twin import __version__
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.io.bag_input import read_vehicle_bag
from floating_bridge_twin.io.contract import (OUTPUTS, SENSOR_INPUTS, SENSOR_QOS,
                                              TOPIC_ADVISED, TOPIC_CONVOY_ADVISED, TOPIC_DIAG,
                                              TOPIC_DISP, TOPIC_DISP_STD, TOPIC_MARKERS,
                                              TOPIC_POSES, TOPIC_POSITION, TOPIC_VEHICLES,
                                              TOPIC_WARNING, TOPICS, VEHICLE_INPUTS)
from floating_bridge_twin.ros import convert as rc
from floating_bridge_twin.ros.params import declare_all
from floating_bridge_twin.ros.qos import qos_profile, topic_qos
from floating_bridge_twin.ros.sensor_params import sensor_layout, sensor_setup
from floating_bridge_twin.ros.services import add_services
from floating_bridge_twin.runtime.params import CHECKED_TEXT, MUTABLE, NUMERIC, PARAMS, validate
from floating_bridge_twin.runtime.twin import LEVEL_TEXT, TickResult, Twin
from floating_bridge_twin.viz.live import LiveViews, status_fields

__all__ = ['TwinNode', 'main']

#: Message class of each contract type.
_MSG = {'std_msgs/msg/Float64': Float64, 'geometry_msgs/msg/PointStamped': PointStamped,
        'geometry_msgs/msg/PoseArray': PoseArray, 'std_msgs/msg/Float64MultiArray':
        Float64MultiArray, 'visualization_msgs/msg/MarkerArray': MarkerArray,
        'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray, 'sensor_msgs/msg/Imu': Imu}


class TwinNode(Node):
    """The floating-bridge digital twin node (name ``twin``); ``runtime`` is its
    :class:`~floating_bridge_twin.runtime.twin.Twin` (state, counters, health; None while
    not configured)."""

    #: Managed (lifecycle) node: the constructor only declares; transitions do the rest.
    MANAGED = False

    def __init__(self, *, context=None, **kwargs):
        super().__init__('twin', context=context, **kwargs)
        declare_all(self, {'config': str(config_dir() / 'reference_50t.yaml')},
                    [p.name for p in PARAMS if p.name != 'vehicle_mass'])
        self.runtime = self.model = self.live = self._timer = None
        self.pubs, self._subs, self._in_names = {}, [], {}
        self.frame_id = self._value('frame_id')
        self._resume = False
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.reset_service = add_services(self)
        if not self.MANAGED:
            self.configure_twin()
            self.activate_twin()

    # ------------------------------------------------------------------ life cycle
    def configure_twin(self) -> None:
        """Load the model, build the twin, its publishers, subscriptions (or input bag),
        recording and live views. Raises BridgeTwinError (one line) on a bad value; what
        was built is then released (:meth:`cleanup_twin`)."""
        try:
            self._configure()
        except BaseException:
            self.cleanup_twin()
            raise

    def _configure(self) -> None:
        cfg = self._value('config')
        self.model = m = BridgeModel.from_yaml(cfg)
        declare_all(self, {'vehicle_mass': float(m.vehicle_mass)})
        bad = validate({n: self._value(n) for n in NUMERIC + CHECKED_TEXT})
        if bad:
            raise InputError(f'twin: invalid parameter: {bad}')
        self.frame_id = self._value('frame_id')
        bag = self._value('input_bag')
        inputs = read_vehicle_bag(bag) if bag else None
        events = inputs.schedule() if inputs else None
        layout = sensor_layout(self)          # None: no sensors section, open loop
        sensors = sensor_setup(self, layout, bag)
        self.runtime = rt = Twin(
            m, {n: self._value(n) for n in MUTABLE}, sim_time=bool(self._value('use_sim_time')),
            input_events=events, input_start_ns=inputs.start_ns if inputs else 0, log=self._log,
            frame_id=self.frame_id, **sensors)
        # publishers only now: they appear once the twin is ready (warmed up)
        self.pubs = {t.name: self._publisher(_MSG[t.type], t.name, topic_qos(t.name))
                     for t in OUTPUTS}
        if inputs:
            self._in_names = {t: self.resolve_topic_name(t) for t in VEHICLE_INPUTS}
            if layout is not None:
                self._in_names.update({t: self.resolve_topic_name(t) for t in SENSOR_INPUTS})
            self.get_logger().info(f'reading vehicle inputs from {bag} ({len(events)} events'
                                   + (f", {len(sensors['sensor_events'])} sensor messages)"
                                      if layout is not None else ')'))
        else:
            depth = self._value('input_depth')
            subs = {t: self.create_subscription(
                _MSG[TOPICS[t].type], t, lambda msg, t=t: self._on_input(t, msg),
                topic_qos(t, depth)) for t in VEHICLE_INPUTS}
            self._in_names = {t: s.topic_name for t, s in subs.items()}
            # released with the others by cleanup_twin (a convoy after it reaches no twin)
            self._subs = list(subs.values()) + [self.create_subscription(
                _MSG[TOPICS[TOPIC_VEHICLES].type], TOPIC_VEHICLES, self._on_vehicles,
                topic_qos(TOPIC_VEHICLES, depth))]
            if layout is not None:      # pontoon sensors, QoS by sensors.qos
                qos = qos_profile(SENSOR_QOS[layout.qos])
                for t in SENSOR_INPUTS:
                    sub = self.create_subscription(
                        _MSG[TOPICS[t].type], t, lambda msg, t=t: self._on_sensor(t, msg), qos)
                    self._subs.append(sub)
                    self._in_names[t] = sub.topic_name
        record_path = self._value('record_path')
        if record_path:
            self._open_recording(record_path)
        rt.start(bool(self._value('advice_process')))
        port, url = self._value('foxglove_port'), self._value('rerun_connect')
        if port or url:
            self.live = LiveViews(m, frame_id=self.frame_id, name=self.get_fully_qualified_name(),
                                  foxglove_port=port, foxglove_host=self._value('foxglove_host'),
                                  rerun_connect=url, log=self._log)
        # real-time hygiene: what is alive after start-up leaves the garbage collector's
        # generations, so a full collection never walks the whole heap inside a tick
        gc.collect()
        gc.freeze()
        rec = rt.recording.recorder
        self.get_logger().info(
            f'twin {__version__}: {m.pontoons} pontoons, dt {m.dt * 1e3:g} ms, '
            f"{rt.p['rate_hz']:g} Hz, frame {self.frame_id}, config {cfg}"
            + (f', recording to {rec.path}' if rec is not None else ''))

    def _publisher(self, msg_type, name: str, qos):
        return self.create_publisher(msg_type, name, qos)

    def _drop_publisher(self, pub) -> None:
        self.destroy_publisher(pub)

    def activate_twin(self) -> None:
        """Start the timer: the twin runs and publishes (after a pause the paused clock
        time is skipped, see :meth:`Twin.resume`)."""
        self._resume = True
        self._make_timer()

    def deactivate_twin(self) -> None:
        """Stop the timer: the twin pauses (state, recording and live views stay)."""
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None

    def cleanup_twin(self) -> None:
        """Release what :meth:`configure_twin` built: timer, publishers, subscriptions,
        live views, the advice process; the recording is finished (idempotent)."""
        self.deactivate_twin()
        for pub in self.pubs.values():
            self._drop_publisher(pub)
        for sub in self._subs:
            self.destroy_subscription(sub)
        self.pubs, self._subs = {}, []
        live, self.live = self.live, None
        if live is not None:
            live.close()
        rt, self.runtime = self.runtime, None
        if rt is not None:
            rt.close()
        gc.unfreeze()

    def _value(self, name: str):
        return self.get_parameter(name).value

    # ------------------------------------------------------------------ parameters
    def _check_parameters(self, params) -> SetParametersResult:
        """On-set callback, validation only: the changed values together with the others
        must pass :func:`runtime.params.validate` (rclpy has checked type and range)."""
        base = self.runtime.p if self.runtime is not None else {
            n: self._value(n) for n in MUTABLE if self.has_parameter(n)}
        new = {**base, **{p.name: p.value for p in params if p.name in MUTABLE}}
        reason = validate(new)
        if reason:
            self.get_logger().warning(f'parameter change rejected: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        """Post-set callback, the side effects: the twin takes the new values (a new
        rate_hz remakes the timer at the next tick)."""
        changed = {p.name: p.value for p in params if p.name in MUTABLE}
        if changed and self.runtime is not None:
            self.runtime.set_params(changed)

    def parameter_snapshot(self) -> dict:
        """Every parameter's value (for the recording's metadata)."""
        return {n: self._value(n) for n in [p.name for p in PARAMS] + ['use_sim_time']}

    # ------------------------------------------------------------------ ticks
    def _make_timer(self):
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._timer = self.create_timer(self.runtime.apply_rate(), self._on_tick)

    def status_msg(self, status, t_ns: int):
        """The DiagnosticArray of a runtime Status: ``<node name>: <task>``, hardware_id
        and frame ``frame_id``."""
        return rc.status_msg(status, t_ns, hardware_id=self.frame_id,
                             node_name=self.get_name(), frame_id=self.frame_id)

    def _on_tick(self):
        rt = self.runtime
        now_ns = self.get_clock().now().nanoseconds
        if now_ns > 0 and rt.rate_pending:
            self._make_timer()
        if now_ns > 0 and self._resume:
            self._resume = False
            rt.resume(now_ns)
        rt.recording.begin_tick()   # the tick's recordings go to the writer at its end
        try:
            res = rt.tick(now_ns)
            if res is not None:
                self._publish(res)
                rt.end_tick(res, self.get_clock().now().nanoseconds)
        finally:
            rt.recording.end_tick()

    def _publish(self, res: TickResult):
        """Convert, publish and record what one tick of the twin returned."""
        m, now, fid = self.model, res.now_ns, self.frame_id
        for e in res.inputs:                        # bag inputs fed in this tick
            self._record(self._in_names[e.topic],
                         rc.input_msg(e.topic, e.value, e.stamp_ns, fid), e.t_ns)
        for e in res.sensor_inputs:                 # the bag's sensor messages fed
            self._record(self._in_names[e.topic],
                         rc.sensor_msg(e.topic, e.stamp_ns, e.frame_id, e.values), e.t_ns)
        for st in res.notices:                      # e.g. the sensor fusion refused
            self._send(TOPIC_DIAG, self.status_msg(st, now), now)
        live = self.live if self.live is not None and self.live.active else None
        if res.numerical is not None:               # the state that failed, first
            msg = self.status_msg(res.numerical, now)
            self._send(TOPIC_DIAG, msg, now)
            if live is not None:
                live.event(now, status_fields(msg.status[0]))
        o = res.outputs
        if o is None:
            return
        # the two per-tick messages go out as CDR built from numpy (io/cdr.py): message
        # objects for 1000 pontoons cost more than a tick
        self._send(TOPIC_POSES, rc.pontoon_poses_cdr(m, o.q, now, o.kin, fid), now)
        self._send(TOPIC_DISP, rc.displacements_cdr(m, o.q), now)
        if o.std_m is not None:                     # the posterior's spread (sensors)
            self._send(TOPIC_DISP_STD, rc.displacement_std_cdr(o.std_m), now)
        w = o.warning
        warning = health = None
        if w is not None:
            # no advised speed goes out before one has been computed (nan until then)
            adv = o.advised_speed_m_s if math.isfinite(o.advised_speed_m_s) else None
            msg = rc.wave_warning_msg(o.assessment, now, advised_speed_m_s=adv,
                                      extra=w.extra, name=f'{self.get_name()}: wave accumulation',
                                      frame_id=fid, hardware_id=fid)
            if w.stale:
                rc.mark_stale(msg, w.stale, w.stale_message)
            self._send(TOPIC_WARNING, msg, now)
            warning = status_fields(msg.status[0]) if live is not None else None
            if w.changed:
                self.get_logger().info(f'wave warning {LEVEL_TEXT[w.level]}: '
                                       f'{msg.status[0].message}')
            if adv is not None:
                self._send(TOPIC_ADVISED, Float64(data=float(adv)), now)
            if o.convoy_speeds_m_s is not None:     # per vehicle, once computed
                self._send(TOPIC_CONVOY_ADVISED, rc.convoy_speeds_cdr(o.convoy_speeds_m_s),
                           now)
        if o.markers:
            self._send(TOPIC_MARKERS, rc.markers_cdr(m, o.q, o.vehicle_x_m, o.has_vehicle, now,
                                                     o.assessment.level, o.kin, fid), now)
        if o.health is not None:
            msg = self.status_msg(o.health, now)
            self._send(TOPIC_DIAG, msg, now)
            health = status_fields(msg.status[0]) if live is not None else None
        if live is not None:
            live.tick(now, o, warning, health)

    def _send(self, topic: str, msg, t_ns: int):
        pub = self.pubs[topic]
        pub.publish(msg)
        self._record(pub.topic_name, msg, t_ns)

    # ------------------------------------------------------------------ inputs
    def _on_input(self, topic: str, msg):
        """A vehicle input message: recorded first, then given to the twin (a position
        with a zero stamp is taken as measured now)."""
        now = self.get_clock().now().nanoseconds
        self._record(self._in_names[topic], msg, now)
        if topic == TOPIC_POSITION:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            self.runtime.on_input(topic, now, float(msg.point.x), stamp or now,
                                  msg.header.frame_id)
        else:
            self.runtime.on_input(topic, now, float(msg.data), now)

    def _on_sensor(self, topic: str, msg):
        """A pontoon-sensor message: recorded first, then checked and queued by the twin
        (a bad one is refused with a diagnostic, never raised)."""
        now = self.get_clock().now().nanoseconds
        self._record(self._in_names[topic], msg, now)
        st = msg.header.stamp
        self.runtime.on_sensor(topic, now, st.sec * 1_000_000_000 + st.nanosec,
                               str(msg.header.frame_id), rc.sensor_values(topic, msg))

    def _on_vehicles(self, msg):
        """A ``vehicles`` message (a convoy, io/contract.py): given to the twin."""
        self.runtime.on_vehicles(self.get_clock().now().nanoseconds, list(msg.data))

    # ------------------------------------------------------------------ recording
    def _open_recording(self, record_path: str):
        """Open the twin's recording of every contract topic, with the parameters, the
        model and the version as metadata."""
        model_meta = {f'{section}.{k}': str(v) for section, body in self.model.to_dict().items()
                      for k, v in body.items()}
        topics = {self._in_names[t]: TOPICS[t].type for t in VEHICLE_INPUTS + SENSOR_INPUTS
                  if t in self._in_names}
        topics.update({p.topic_name: TOPICS[name].type for name, p in self.pubs.items()})
        self.runtime.recording.open(
            record_path, record_dir=self._value('record_dir'),
            overwrite=bool(self._value('record_overwrite')),
            max_bytes=self._value('record_max_bytes'),
            max_duration_s=self._value('record_max_duration_s'), topics=topics,
            metadata={'floating_bridge_twin.parameters':
                      {k: str(v) for k, v in self.parameter_snapshot().items()},
                      'floating_bridge_twin.model': model_meta,
                      'floating_bridge_twin.version': {'version': __version__}})

    def _record(self, topic: str, msg, t_ns: int):
        rec = self.runtime.recording
        if rec.active:                  # serialise only what is recorded
            rec.record(topic, msg if isinstance(msg, bytes) else serialize_message(msg), t_ns)

    def finish_recording(self):
        """Drain and finish the recording (idempotent; also on a part-built node)."""
        rt = getattr(self, 'runtime', None)
        if rt is not None:
            rt.recording.finish()

    def _log(self, level: str, text: str):
        """The twin's log: rclpy's logger (one call per severity: rclpy keys its loggers
        by call site), or stderr once the context is shut down (no /rosout then)."""
        if not self.context.ok():
            print(f'[twin] {text}', file=sys.stderr)
        elif level == 'error':
            self.get_logger().error(text)
        elif level == 'warning':
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def destroy_node(self):
        live = getattr(self, 'live', None)      # None: the constructor failed part-way
        if live is not None:
            live.close()
        rt = getattr(self, 'runtime', None)
        if rt is not None:
            rt.close()
        return super().destroy_node()
