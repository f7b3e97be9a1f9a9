"""The Foxglove live view: a WebSocket server (``foxglove-sdk``) with the bridge as a 3-D scene.

:class:`FoxgloveLive` runs the SDK's server (protocol ``foxglove.sdk.v1``) on its own
:class:`foxglove.Context` (never the global one) and logs, in frame ``frame_id``:

``/bridge/scene`` (``foxglove.SceneUpdate``, protobuf; at the markers rate)
    entity ``pontoons`` (one cube per pontoon at its hull-box centre, pitched by theta_k,
    coloured by the warning level; above ``SCENE_CUBES_MAX`` pontoons one line through
    the nodes, as thick as a pontoon is deep: a cube object per pontoon costs ~50 ms a
    scene at N = 1000, ``benchmarks/bench_live.py``), ``water`` (the line z = 0 beyond both ends),
    ``vehicle`` (a box on the deck; deleted while no vehicle is known) and ``hill`` (an
    arrow down onto the accumulation ahead of the vehicle with its height in cm; deleted
    below ``HILL_MIN_M``). Geometry: :mod:`floating_bridge_twin.viz.geometry`, the same
    as the rerun replay's.
``/bridge/wave_warning`` (JSON, schema ``floating_bridge_twin.WaveWarning``)
    the warning as the node published it: ``level`` (0 OK, 1 WARN, 2 ERROR, 3 STALE),
    ``level_name``, ``name``, ``message``, ``hardware_id`` and ``values``: every key of
    the DiagnosticStatus, a number where the value is one (plottable), else the text.
``/diagnostics`` (JSON, schema ``floating_bridge_twin.Status``)
    node health and one-off events (reset, numerical error), the same fields.

Messages are built only while a client subscribes to the channel. The layout
``msg_config/foxglove_layout.json`` (:func:`layout`) shows the scene and the warning.
"""

from __future__ import annotations

import json
import math

import foxglove
from foxglove import messages as fm
from foxglove.channels import SceneUpdateChannel

from floating_bridge_twin.viz.geometry import (HILL_MIN_M, LEVEL_COLORS, box_centers,
                                               hill_top, hinge_points, vehicle_box)

__all__ = ['FoxgloveLive', 'SCENE_CUBES_MAX', 'SCENE_TOPIC', 'WARNING_TOPIC', 'HEALTH_TOPIC',
           'STATUS_SCHEMA', 'layout', 'json_fields', 'scene_update']

SCENE_TOPIC = '/bridge/scene'
WARNING_TOPIC = '/bridge/wave_warning'
HEALTH_TOPIC = '/diagnostics'
_LEVEL_NAMES = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
_STALE_RGB = (150, 150, 165)
#: Above this many pontoons the scene draws them as one line through the nodes.
SCENE_CUBES_MAX = 100


def _schema(title: str) -> dict:
    return {'title': title, 'type': 'object', 'properties': {
        'level': {'type': 'integer', 'description': '0 OK, 1 WARN, 2 ERROR, 3 STALE'},
        'level_name': {'type': 'string'}, 'name': {'type': 'string'},
        'message': {'type': 'string'}, 'hardware_id': {'type': 'string'},
        'values': {'type': 'object', 'description': 'the key/values of the status (units '
                   'in the key names); numbers where the value is one',
                   'additionalProperties': {'type': ['number', 'string', 'null']}}}}


#: JSON schemas of the warning and health channels.
STATUS_SCHEMA = {WARNING_TOPIC: _schema('floating_bridge_twin.WaveWarning'),
                 HEALTH_TOPIC: _schema('floating_bridge_twin.Status')}


def _value(text: str):
    """A status value as JSON: a finite number where it parses as one, None for nan/inf,
    else the text (true/false stay text: they are words in the message)."""
    try:
        v = float(text)
    except ValueError:
        return text
    return v if math.isfinite(v) else None


def json_fields(fields: dict) -> dict:
    """The JSON message of a status given as :func:`~floating_bridge_twin.viz.live.status_fields`."""
    level = int(fields['level'])
    return {'level': level, 'level_name': _LEVEL_NAMES.get(level, str(level)),
            'name': fields['name'], 'message': fields['message'],
            'hardware_id': fields.get('hardware_id', ''),
            'values': {k: _value(v) for k, v in fields['values'].items()}}


def _color(rgb, a: float = 1.0) -> fm.Color:
    return fm.Color(r=rgb[0] / 255.0, g=rgb[1] / 255.0, b=rgb[2] / 255.0, a=a)


def _pose(x: float, y: float, z: float, theta: float = 0.0) -> fm.Pose:
    h = 0.5 * theta
    return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=float(z)),
                   orientation=fm.Quaternion(x=0.0, y=math.sin(h), z=0.0, w=math.cos(h)))


def _stamp(t_ns: int) -> fm.Timestamp:
    t_ns = max(int(t_ns), 0)
    return fm.Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)


class FoxgloveLive:
    """A Foxglove WebSocket server showing one bridge (see the module docstring).

    :param port: TCP port (0: any free one, see :attr:`port`); :param host: address.
    """

    def __init__(self, model, *, frame_id: str, name: str, host: str = '127.0.0.1',
                 port: int = 8765):
        self.model, self.frame_id, self.host = model, frame_id, host
        self.ctx = foxglove.Context()
        self.scene_channel = SceneUpdateChannel(SCENE_TOPIC, context=self.ctx)
        self.status_channels = {
            topic: foxglove.Channel(topic, schema=schema, context=self.ctx)
            for topic, schema in STATUS_SCHEMA.items()}
        self.server = foxglove.start_server(name=f'floating_bridge_twin {name}', host=host,
                                            port=port, context=self.ctx)
        self.scenes = 0

    @property
    def port(self) -> int:
        return self.server.port

    def describe(self) -> str:
        return (f'ws://{self.host}:{self.port} (foxglove.sdk.v1; open it in Foxglove with '
                'msg_config/foxglove_layout.json)')

    # ---------------------------------------------------------------- channels
    def warning(self, t_ns: int, fields: dict) -> None:
        self._status(WARNING_TOPIC, t_ns, fields)

    def health(self, t_ns: int, fields: dict) -> None:
        self._status(HEALTH_TOPIC, t_ns, fields)

    def _status(self, topic: str, t_ns: int, fields: dict) -> None:
        ch = self.status_channels[topic]
        if ch.has_sinks():
            ch.log(json_fields(fields), log_time=max(int(t_ns), 0))

    def scene(self, frame, level: int | None) -> None:
        """The SceneUpdate of one :class:`~floating_bridge_twin.viz.live.LiveFrame`."""
        if not self.scene_channel.has_sinks():
            return
        self.scene_channel.log(self.scene_update(frame, level), log_time=max(frame.t_ns, 0))
        self.scenes += 1

    def scene_update(self, frame, level: int | None) -> fm.SceneUpdate:
        return scene_update(self.model, self.frame_id, frame, level)

    def close(self) -> None:
        """Stop the server (idempotent)."""
        self.server.stop()


def scene_update(model, frame_id: str, frame, level: int | None) -> fm.SceneUpdate:
    """The bridge at ``frame`` (a :class:`~floating_bridge_twin.viz.live.LiveFrame`) as a
    SceneUpdate in ``frame_id``: entities pontoons, water, vehicle, hill (see the module
    docstring); ``level`` colours the pontoons and the hill.
    """
    m, fid, stamp = model, frame_id, _stamp(frame.t_ns)
    rgb = LEVEL_COLORS.get(level, _STALE_RGB)
    if m.pontoons <= SCENE_CUBES_MAX:
        size = fm.Vector3(x=m.pontoon_length, y=m.pontoon_width, z=m.pontoon_depth)
        centres = box_centers(m, frame.centroids_m, frame.theta_rad)
        pontoons = fm.SceneEntity(timestamp=stamp, frame_id=fid, id='pontoons', cubes=[
            fm.CubePrimitive(pose=_pose(*c, theta=th), size=size, color=_color(rgb))
            for c, th in zip(centres, frame.theta_rad)])
    else:
        nodes = hinge_points(m, frame.centroids_m, frame.theta_rad)
        pontoons = fm.SceneEntity(timestamp=stamp, frame_id=fid, id='pontoons', lines=[
            fm.LinePrimitive(pose=_pose(0.0, 0.0, 0.0), thickness=m.pontoon_depth,
                             color=_color(rgb), points=[fm.Point3(x=float(x), y=float(y),
                                                                  z=float(z))
                                                        for x, y, z in nodes])])
    L = m.bridge_length
    entities = [
        pontoons,
        fm.SceneEntity(timestamp=stamp, frame_id=fid, id='water', lines=[fm.LinePrimitive(
            pose=_pose(0.0, 0.0, 0.0), thickness=0.05, color=_color((40, 110, 200), 0.8),
            points=[fm.Point3(x=-0.1 * L), fm.Point3(x=1.1 * L)])])]
    deletions = []
    if math.isfinite(frame.vehicle_x_m):
        c, tilt, (lx, wy, hz) = vehicle_box(m, frame.centroids_m, frame.theta_rad,
                                            frame.vehicle_x_m)
        entities.append(fm.SceneEntity(
            timestamp=stamp, frame_id=fid, id='vehicle', cubes=[fm.CubePrimitive(
                pose=_pose(*c, theta=tilt), size=fm.Vector3(x=lx, y=wy, z=hz),
                color=_color((40, 170, 60)))]))
    else:
        deletions.append(fm.SceneEntityDeletion(timestamp=stamp, id='vehicle'))
    acc, x_acc = frame.accumulation_m, frame.accumulation_x_m
    if math.isfinite(acc) and acc >= HILL_MIN_M and math.isfinite(x_acc):
        top = hill_top(m, frame.centroids_m, frame.theta_rad, x_acc)
        ahead = frame.accumulation_ahead_m
        label = f'hill {100 * acc:.1f} cm' + (
            f', {ahead:.1f} m ahead' if math.isfinite(ahead) else '')
        hrgb = LEVEL_COLORS.get(level, (200, 200, 200))
        entities.append(fm.SceneEntity(
            timestamp=stamp, frame_id=fid, id='hill',
            # an arrow along its pose's +x: pitched by +90 deg about y it points down
            arrows=[fm.ArrowPrimitive(pose=_pose(top[0], 0.0, top[2] + 4.0,
                                                 theta=0.5 * math.pi),
                                      shaft_length=3.0, shaft_diameter=0.24,
                                      head_length=0.8, head_diameter=0.6,
                                      color=_color(hrgb))],
            texts=[fm.TextPrimitive(pose=_pose(top[0], 0.0, top[2] + 4.6), billboard=True,
                                    font_size=14.0, scale_invariant=True,
                                    color=_color(hrgb), text=label)]))
    else:
        deletions.append(fm.SceneEntityDeletion(timestamp=stamp, id='hill'))
    return fm.SceneUpdate(deletions=deletions, entities=entities)


def layout() -> str:
    """The Foxglove layout (JSON) of ``msg_config/foxglove_layout.json``: the 3-D scene on
    the left; on the right the warning level (an indicator), the warning's fields, and
    the accumulation ahead of the vehicle against time."""
    import foxglove.layouts as fl
    w = WARNING_TOPIC
    panel = fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=3, content=fl.ThreeDeePanel(
            title='Bridge (m)', config=fl.ThreeDeeConfig(topics={
                SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))),
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction='column', items=[
            fl.SplitItem(proportion=1, content=fl.IndicatorPanel(
                title='Wave warning', config=fl.IndicatorConfig(
                    path=f'{w}.level', style='background', rules=[
                        fl.IndicatorRule(operator='=', raw_value='3', color='#808080',
                                         label='STALE'),
                        fl.IndicatorRule(operator='=', raw_value='2', color='#e6281a',
                                         label='ERROR'),
                        fl.IndicatorRule(operator='=', raw_value='1', color='#f0b414',
                                         label='WARN')],
                    fallback_color='#5ab45a', fallback_label='OK'))),
            fl.SplitItem(proportion=3, content=fl.RawMessagesPanel(
                title='Wave warning fields', config=fl.RawMessagesConfig(topic_path=w))),
            fl.SplitItem(proportion=2, content=fl.PlotPanel(
                title='Accumulation ahead (m)', config=fl.PlotConfig(paths=[
                    fl.PlotSeries(value=f'{w}.values.accumulation_m',
                                  label='accumulation_m')])))]))])
    return json.dumps(json.loads(fl.Layout(content=panel).to_json()), indent=2) + '\n'
