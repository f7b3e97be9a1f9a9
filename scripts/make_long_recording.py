"""Write a long synthetic twin recording (MCAP) for the replay benchmark.

    .venv/bin/python scripts/make_long_recording.py /tmp/long.mcap [--hours 1.0] [--rate 100]

Same topics, message types, rates and metadata as the ``twin`` node writes
(poses and node displacements at ``--rate`` Hz, markers / wave warning / advised speed
at 10 Hz, diagnostics at 1 Hz, vehicle speed 50 Hz, position 10 Hz, mass 1 Hz), built
with the node's own conversion functions (``ros/convert.py``) and ``McapRecorder``.
The bridge motion is synthetic, not simulated (an hour of simulation would take an
hour): a 50 t vehicle crosses at 10 m/s back and forth and the deck carries a trough
under it and a hill ahead of it, so the wave warning changes level now and then.
Generate into /tmp; do not commit the output (about 1 GB per hour at 100 Hz).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from floating_bridge_twin.io.contract import FRAME_ID  # noqa: E402
from floating_bridge_twin.ros import convert as rc  # noqa: E402
from floating_bridge_twin.runtime.wave_detector import WaveDetector  # noqa: E402
from floating_bridge_twin.core.kinematics import kinematics  # noqa: E402
from floating_bridge_twin.core.model import BridgeModel  # noqa: E402
from floating_bridge_twin.io.recorder import McapRecorder  # noqa: E402
from floating_bridge_twin.core.state import equilibrium_node_height  # noqa: E402

T0_NS = 1_735_689_600_000_000_000          # 2025-01-01T00:00:00Z, as the bundled bags


def deck_shape(model: BridgeModel, x_v: float) -> np.ndarray:
    """Synthetic node displacements (N+1,) m: a 0.35 m trough under the vehicle, a 6 cm
    hill 15 m ahead of it (when on the bridge)."""
    nx = np.arange(model.pontoons + 1) * model.pontoon_length
    if not 0.0 <= x_v <= model.bridge_length:
        return np.zeros(nx.size)
    d = nx - x_v
    return -0.35 * np.exp(-(d / 8.0) ** 2) + 0.06 * np.exp(-((d - 15.0) / 6.0) ** 2)


def q_from_nodes(model: BridgeModel, z_nodes: np.ndarray) -> np.ndarray:
    """Coordinates (z1, th1, a2..aN) of a chain whose hinge line passes the node heights."""
    l = model.pontoon_length
    th = -np.arcsin(np.clip(np.diff(z_nodes) / l, -1.0, 1.0))
    if model.hinge_play is not None:                      # keep the hinges within play
        rel = np.clip(np.diff(th), -model.hinge_play, model.hinge_play)
        th = np.concatenate([[th[0]], th[0] + np.cumsum(rel)])
    return np.concatenate([[z_nodes[0], th[0]], np.diff(th)])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('out', help='MCAP file to write (overwritten)')
    ap.add_argument('--hours', type=float, default=1.0, help='recording length, h')
    ap.add_argument('--rate', type=float, default=100.0, help='pose rate, Hz')
    a = ap.parse_args(argv)
    model = BridgeModel.from_yaml(ROOT / 'msg_config' / 'reference_50t_coefficients.yaml')
    z_eq = equilibrium_node_height(model)
    meta_model = {f'{s}.{k}': str(v) for s, body in model.to_dict().items()
                  for k, v in body.items()}
    period_ns = int(round(1e9 / a.rate))
    frames = int(round(a.hours * 3600.0 * a.rate))
    det = WaveDetector(0.05, 0.15, 30.0)
    speed = 10.0
    L = model.bridge_length
    cycle = (L + 40.0) / speed                               # one crossing, s
    wall0 = time.perf_counter()
    rec = McapRecorder(a.out, overwrite=True, metadata={
        'floating_bridge_twin.parameters': {'rate_hz': str(a.rate), 'markers_hz': '10.0',
                                            'synthetic': 'scripts/make_long_recording.py'},
        'floating_bridge_twin.model': meta_model,
        'floating_bridge_twin.version': {'version': 'synthetic'}})
    topics = {'/vehicle/speed': 'std_msgs/msg/Float64',
              '/vehicle/position': 'geometry_msgs/msg/PointStamped',
              '/vehicle/mass': 'std_msgs/msg/Float64',
              '/bridge/pontoon_poses': 'geometry_msgs/msg/PoseArray',
              '/bridge/node_displacements': 'std_msgs/msg/Float64MultiArray',
              '/bridge/markers': 'visualization_msgs/msg/MarkerArray',
              '/bridge/wave_warning': 'diagnostic_msgs/msg/DiagnosticArray',
              '/bridge/advised_speed': 'std_msgs/msg/Float64',
              '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
    with rec:
        for t, typ in topics.items():
            rec.register(t, typ)
        for i in range(frames):
            t_ns = T0_NS + i * period_ns
            t_s = i * period_ns * 1e-9
            x_v = (t_s % cycle) * speed - 20.0
            q = q_from_nodes(model, z_eq + deck_shape(model, x_v))
            kin = kinematics(q, np.zeros_like(q), model.pontoon_length)
            w = lambda topic, msg: rec.write(topic, serialize_message(msg), t_ns)  # noqa: E731
            w('/bridge/pontoon_poses', rc.pontoon_poses(model, q, t_ns, kin))
            w('/bridge/node_displacements', rc.displacements_msg(model, q))
            tenth = i % max(1, int(round(a.rate / 10))) == 0
            if i % max(1, int(round(a.rate / 50))) == 0:
                w('/vehicle/speed', Float64(data=speed))
            if tenth:
                p = PointStamped()
                p.header.stamp = rc.stamp_from_ns(t_ns)
                p.header.frame_id = FRAME_ID
                p.point.x = x_v
                w('/vehicle/position', p)
                stops = np.zeros(model.pontoons - 1)
                assess = det.update(model, q, stops, x_v, True, kin)
                adv = speed if assess.level == 0 else speed * min(
                    1.0, det.warn_m / max(assess.accumulation_m, 1e-9))   # a stand-in rule
                w('/bridge/wave_warning', rc.wave_warning_msg(assess, t_ns,
                                                               advised_speed_m_s=adv))
                w('/bridge/advised_speed', Float64(data=adv))
                w('/bridge/markers', rc.markers_msg(model, q, x_v, True, t_ns,
                                                    assess.level, kin))
            if i % max(1, int(round(a.rate))) == 0:
                w('/vehicle/mass', Float64(data=50000.0))
                st = DiagnosticStatus(level=DiagnosticStatus.OK, name='twin: node health',
                                      hardware_id='twin', message='running',
                                      values=[KeyValue(key='sim_time_s', value=f'{t_s:.3f}')])
                w('/diagnostics', DiagnosticArray(header=rc.header(t_ns), status=[st]))
            if i and i % 36000 == 0:
                print(f'{i / frames * 100:5.1f} %  {rec.message_count} messages  '
                      f'{time.perf_counter() - wall0:.0f} s', file=sys.stderr)
    size = Path(a.out).stat().st_size
    print(f'{a.out}: {rec.message_count} messages, {frames} pose frames, '
          f'{frames * period_ns * 1e-9:.0f} s, {size / 1e6:.1f} MB, '
          f'written in {time.perf_counter() - wall0:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
