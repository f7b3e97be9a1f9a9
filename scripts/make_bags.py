#!/usr/bin/env python3
"""Write the bundled vehicle bags ``bags/*.mcap`` and ``bags/README.md``.

Deterministic: each case has a fixed seed (CRC-32 of its name) and a fixed
time base, so re-running gives byte-identical files (for the pinned rosbags).

    .venv/bin/python scripts/make_bags.py            # all cases into bags/
    .venv/bin/python scripts/make_bags.py --only crossing_50t_03ms --out /tmp/b

Each bag is written with the rosbags rosbag2 writer (version 9, MCAP storage),
then its single ``.mcap`` file is moved out of the rosbag2 directory: the
file is self-contained (ros2msg schemas, CDR payloads, an empty QoS list per channel and
the rosbag2 metadata record, whose ``custom_data`` holds the profile and sensor
parameters as JSON).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from floating_bridge_twin.io import msgdefs  # noqa: E402
from floating_bridge_twin.io.contract import FRAME_ID as POSITION_FRAME_ID  # noqa: E402
from floating_bridge_twin.io.contract import (  # noqa: E402
    TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED, TOPIC_TYPES)
from floating_bridge_twin.io.vehicle_profiles import (  # noqa: E402
    DEFAULT_BRIDGE_LENGTH_M, SensorMessages, VehicleProfile, constant_speed, realistic_crossing,
    sample_sensors)

#: Bag time base: 2025-01-01T00:00:00Z; profile t = 0 is this instant.
T0_NS = 1_735_689_600 * 1_000_000_000
#: Seconds of context before a constant-speed vehicle enters the bridge (x = 0).
LEAD_TIME_S = 2.0
#: The vehicle is driven until this far past the right end of the bridge.
END_MARGIN_M = 5.0
#: Sensor settings shared by all bags (see io.vehicle_profiles.sample_sensors).
SENSORS = dict(speed_rate_hz=50.0, position_rate_hz=10.0, mass_rate_hz=1.0,
               position_noise_m=0.05, speed_noise_m_s=0.02, timestamp_jitter_s=0.002,
               latency_s=(0.001, 0.005))
#: Metadata keys (in the rosbag2 metadata record's custom_data).
META_PROFILE = 'floating_bridge_twin.profile'
META_SENSORS = 'floating_bridge_twin.sensors'


@dataclass(frozen=True)
class Case:
    name: str
    make_profile: Callable[[], VehicleProfile]

    @property
    def seed(self) -> int:
        return zlib.crc32(self.name.encode())


def _constant(name: str, mass_kg: float, speed_m_s: float) -> Case:
    def make() -> VehicleProfile:
        return constant_speed(
            speed_m_s, mass_kg, start_x_m=-LEAD_TIME_S * speed_m_s,
            end_x_m=DEFAULT_BRIDGE_LENGTH_M + END_MARGIN_M, name=name,
            description=(f'{mass_kg / 1000:g} t at a constant {speed_m_s:g} m/s, entering the '
                         f'bridge (x = 0) {LEAD_TIME_S:g} s after the start, until '
                         f'{END_MARGIN_M:g} m past the right end'))
    return Case(name, make)


def _realistic() -> VehicleProfile:
    return realistic_crossing(50_000.0, name='realistic_crossing_50t',
                              end_margin_m=END_MARGIN_M)


CASES: tuple[Case, ...] = (
    _constant('crossing_50t_03ms', 50_000.0, 3.0),
    _constant('crossing_50t_06ms', 50_000.0, 6.0),
    _constant('crossing_50t_09ms', 50_000.0, 9.0),
    _constant('crossing_50t_10ms', 50_000.0, 10.0),
    _constant('crossing_50t_15ms', 50_000.0, 15.0),
    _constant('crossing_135t_1p87ms', 135_000.0, 1.87),
    Case('realistic_crossing_50t', _realistic),
)


def case_by_name(name: str) -> Case:
    for case in CASES:
        if case.name == name:
            return case
    raise SystemExit(f'unknown case {name!r}; known: {", ".join(c.name for c in CASES)}')


def generate(case: Case) -> tuple[VehicleProfile, SensorMessages]:
    """The profile and sensor messages of one case (deterministic)."""
    profile = case.make_profile()
    return profile, sample_sensors(profile, t0_ns=T0_NS, seed=case.seed, **SENSORS)


def _json(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(',', ':'))


def write_bag(case: Case, out_dir: Path) -> tuple[Path, VehicleProfile, SensorMessages]:
    """Write ``out_dir/<case.name>.mcap`` (replacing it); returns the path and inputs."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    profile, sensors = generate(case)
    ts = get_typestore(Stores.ROS2_KILTED)
    Float64 = ts.types['std_msgs/msg/Float64']
    PointStamped = ts.types['geometry_msgs/msg/PointStamped']
    Header = ts.types['std_msgs/msg/Header']
    Time = ts.types['builtin_interfaces/msg/Time']
    Point = ts.types['geometry_msgs/msg/Point']

    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f'{case.name}.mcap'
    with tempfile.TemporaryDirectory(dir=out_dir, prefix='.make_bags_') as tmp:
        bag_dir = Path(tmp) / case.name
        with Writer(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            writer.set_custom_data(META_PROFILE, _json({
                'name': profile.name, 'description': profile.description,
                **dict(profile.params)}))
            writer.set_custom_data(META_SENSORS, _json(
                {**sensors.params, 'time_base': 'profile t=0 is t0_ns (2025-01-01T00:00:00Z)'}))
            conns = {}
            for topic in (TOPIC_SPEED, TOPIC_POSITION, TOPIC_MASS):
                msgtype = TOPIC_TYPES[topic]
                conns[topic] = writer.add_connection(
                    '/' + topic, msgtype, msgdef=msgdefs.msgdef(msgtype),
                    rihs01=ts.hash_rihs01(msgtype))
            for msg in sensors.messages():
                msgtype = TOPIC_TYPES[msg.topic]
                if msg.topic == TOPIC_POSITION:
                    sec, nsec = divmod(msg.stamp_ns, 1_000_000_000)
                    obj = PointStamped(
                        header=Header(stamp=Time(sec=sec, nanosec=nsec),
                                      frame_id=POSITION_FRAME_ID),
                        point=Point(x=msg.value, y=0.0, z=0.0))
                else:
                    obj = Float64(data=msg.value)
                writer.write(conns[msg.topic], msg.log_ns, bytes(ts.serialize_cdr(obj, msgtype)))
        os.replace(bag_dir / f'{case.name}.mcap', target)
    return target, profile, sensors


def _readme(rows: list[dict]) -> str:
    s = SENSORS
    lines = [
        '# Vehicle bags',
        '',
        'Synthetic vehicle crossings of the default bridge (15 pontoons x 6.7 m =',
        f'{DEFAULT_BRIDGE_LENGTH_M:g} m) on the topics of the vehicle input contract. Generated by',
        '`scripts/make_bags.py` from `floating_bridge_twin.io.vehicle_profiles`; do not edit',
        'by hand. Regenerate (deterministic, byte-identical for the pinned rosbags):',
        '',
        '    .venv/bin/python scripts/make_bags.py',
        '',
        'Read them with `floating_bridge_twin.io.bag_input.read_vehicle_bag(path)`, with',
        '`rosbags.highlevel.AnyReader([Path(path)])`, with',
        '`mcap_ros2.reader.read_ros2_messages(path)`, or play them with',
        '`ros2 bag play bags/<name>.mcap` (add `--clock` for `/clock`; it is not in the bags).',
        '',
        '## Format',
        '',
        '- Single self-contained MCAP files (profile `ros2`, written by the rosbags',
        '  rosbag2 writer, version 9; the rosbag2 `metadata.yaml` is embedded as the',
        '  `rosbag2` metadata record), ros2msg schemas, CDR payloads, uncompressed.',
        '- Topics (fully-qualified, as `ros2 bag record` stores them):',
        '  - `/vehicle/speed` std_msgs/msg/Float64, m/s along the bridge axis (>= 0).',
        '  - `/vehicle/position` geometry_msgs/msg/PointStamped, `header.frame_id` =',
        '    `bridge`, `header.stamp` = measurement time, `point.x` = m along the deck',
        '    from the left end (negative: on the left shore approach), y = z = 0.',
        '  - `/vehicle/mass` std_msgs/msg/Float64, kg (first message at the start).',
        '- Time base: profile t = 0 s is 2025-01-01T00:00:00Z',
        f'  (`{T0_NS}` ns). Log time = measurement time + transport latency.',
        f'- Sensors (all bags): speed {s["speed_rate_hz"]:g} Hz with Gaussian noise',
        f'  std {s["speed_noise_m_s"]:g} m/s (clipped at 0 m/s); position {s["position_rate_hz"]:g} Hz',
        f'  with Gaussian noise std {s["position_noise_m"]:g} m (GNSS/odometer-like); mass',
        f'  {s["mass_rate_hz"]:g} Hz, exact. Measurement-time jitter: Gaussian std',
        f'  {s["timestamp_jitter_s"] * 1e3:g} ms (clipped to +-min(4 std, period/4)), random phase per',
        f'  topic; latency uniform {s["latency_s"][0] * 1e3:g}-{s["latency_s"][1] * 1e3:g} ms. '
        'Seed: CRC-32 of the bag name.',
        '- Constant-speed bags start '
        f'{LEAD_TIME_S:g} s before the vehicle enters the bridge (x = -{LEAD_TIME_S:g} s',
        f'  x speed) and end when it is {END_MARGIN_M:g} m past the right end '
        f'(x = {DEFAULT_BRIDGE_LENGTH_M + END_MARGIN_M:g} m).',
        '- Profile and sensor parameters are in the bag too: rosbag2 metadata',
        f'  `custom_data` keys `{META_PROFILE}` and `{META_SENSORS}` (JSON).',
        '',
        '## Bags',
        '',
        '| file | mass | motion | duration | x range | speed / position / mass msgs | seed | size |',
        '|---|---|---|---|---|---|---|---|',
    ]
    for r in rows:
        lines.append(
            f'| `{r["file"]}` | {r["mass_t"]:g} t | {r["motion"]} | {r["duration_s"]:.2f} s '
            f'| {r["x0"]:.2f} .. {r["x1"]:.2f} m | {r["n_speed"]} / {r["n_position"]} / '
            f'{r["n_mass"]} | {r["seed"]} | {r["size_kb"]:.0f} kB |')
    real = next((r for r in rows if r['kind'] == 'realistic_crossing'), None)
    if real is not None:
        p = real['params']
        lines += [
            '',
            '## The realistic crossing',
            '',
            f'`{real["file"]}`: {p["mass_kg"] / 1000:g} t. Approach from x = {p["start_x_m"]:g} m at '
            f'{p["approach_speed_m_s"]:g} m/s; from x = 0 accelerate at {p["accel_m_s2"]:g} m/s^2 to '
            f'{p["peak_speed_m_s"]:g} m/s; cruise; brake at {p["decel_m_s2"]:g} m/s^2 to stand still at '
            f'x = {p["stop_x_m"]:g} m for {p["stop_duration_s"]:g} s; move off at {p["accel_m_s2"]:g} '
            f'm/s^2 to {p["exit_speed_m_s"]:g} m/s and leave at x = {p["end_x_m"]:g} m. Acceleration is',
            'piecewise constant (no jerk limit); speed is linear between profile samples',
            'and position is its exact integral.',
        ]
    total = sum(r['size_kb'] for r in rows)
    lines += ['', f'Total: {total:.0f} kB.', '',
              '## Other bags', '',
              '- `bags/convoys.md`: the convoy bags `convoy_4x50t_*.mcap`',
              '  (`scripts/make_convoy_bags.py`).',
              '- `bags/sensors.md`: the pontoon-sensor bags `sensors_50t_06ms.mcap` (a',
              '  coefficient-water truth, for `reference_50t_coefficients.yaml`) and',
              '  `sensors_50t_06ms_bem.mcap` (a bem-water truth, for the default',
              '  `reference_50t.yaml`): IMUs on five pontoons, the vehicle topics without the',
              '  mass, each with its truth `<stem>_truth.csv` (`scripts/make_sensor_bags.py`).', '']
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=REPO / 'bags',
                        help='output directory (default: the repository bags/)')
    parser.add_argument('--only', nargs='+', metavar='NAME', help='write only these cases')
    parser.add_argument('--no-readme', action='store_true', help='do not write README.md')
    args = parser.parse_args(argv)
    cases = [case_by_name(n) for n in args.only] if args.only else list(CASES)
    rows = []
    for case in cases:
        path, profile, sensors = write_bag(case, args.out)
        p = profile.params
        motion = (f'constant {p["speed_m_s"]:g} m/s' if p['kind'] == 'constant_speed' else
                  f'{p["approach_speed_m_s"]:g} -> {p["peak_speed_m_s"]:g} m/s, stop '
                  f'{p["stop_duration_s"]:g} s at {p["stop_x_m"]:g} m, -> {p["exit_speed_m_s"]:g} m/s')
        rows.append(dict(file=path.name, kind=p['kind'], params=dict(p),
                         mass_t=profile.mass_kg / 1000, motion=motion,
                         duration_s=profile.duration_s, x0=profile.x_m[0], x1=profile.x_m[-1],
                         n_speed=len(sensors.speed), n_position=len(sensors.position),
                         n_mass=len(sensors.mass), seed=case.seed,
                         size_kb=path.stat().st_size / 1000))
        print(f'{path}  {path.stat().st_size / 1000:.0f} kB  {profile.duration_s:.2f} s  '
              f'{len(sensors.speed)}/{len(sensors.position)}/{len(sensors.mass)} msgs')
    if not args.no_readme and not args.only:
        (args.out / 'README.md').write_text(_readme(rows), encoding='utf-8')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
