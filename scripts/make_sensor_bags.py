#!/usr/bin/env python3
"""Write the bundled pontoon-sensor bags ``bags/sensors_50t_06ms.mcap`` and
``bags/sensors_50t_06ms_bem.mcap``, their truth CSVs and ``bags/sensors.md``.

Twin experiments' measurements: the reference bridge with a truth that differs from the
scenario where the twin cannot know (hinge play x 1.5, a 65 t vehicle where the scenario
says 50 t), the vehicle at 6 m/s entering the bridge 2 s after the start (vehicle.start_x
= -12 m); 5 IMUs on pontoons 0, 4, 7, 10, 14 at 100 Hz with the noise of the bundled
parameters file (msg_config/twin_params.yaml); no GNSS; no ``vehicle/mass`` (the estimator
is to find it). One bag per water model, for the twin of that config:
``sensors_50t_06ms`` under the coefficient water (msg_config/reference_50t_coefficients.yaml,
the model the estimator's ensemble kernel steps) and ``sensors_50t_06ms_bem`` under the bem
water of the default msg_config/reference_50t.yaml (the truth a user of the default meets;
its ensemble steps the band_mass coefficient surrogate, docs/estimation.md "Under bem
water"). Made with the package's own ``make-sensor-bag``
(floating_bridge_twin/cli/cmd_sensor_bag.py); seed: CRC-32 of the bag name; the truth CSV
at 100 rows per second. Deterministic: re-running gives the same files.

    .venv/bin/python scripts/make_sensor_bags.py [--out DIR] [--only NAME]
"""
from __future__ import annotations

import argparse
import sys
import zlib
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from floating_bridge_twin.cli.cmd_sensor_bag import make_sensor_bag  # noqa: E402
from floating_bridge_twin.core.model import BridgeModel  # noqa: E402

# (bag name, scenario): the same truth perturbation under each water model
BAGS = (('sensors_50t_06ms', REPO / 'msg_config' / 'reference_50t_coefficients.yaml'),
        ('sensors_50t_06ms_bem', REPO / 'msg_config' / 'reference_50t.yaml'))
SPEED_M_S, START_X_M, MASS_KG, PLAY_FACTOR = 6.0, -12.0, 65_000.0, 1.5
SENSORS = '0,4,7,10,14'
RATE_HZ, TRUTH_RATE_HZ = 100.0, 100.0


def truth_text(config: Path) -> str:
    """The --truth of a bundled bag (hinge play x 1.5 of the scenario ``config``'s)."""
    play = BridgeModel.from_yaml(config).hinge_play * PLAY_FACTOR
    return (f'bridge.hinge_play={play!r},vehicle.mass={MASS_KG!r},'
            f'vehicle.speed={SPEED_M_S!r},vehicle.start_x={START_X_M!r}')


def _shocks(bag: Path) -> tuple[int, float]:
    """IMU readings of ``bag`` with |linear_acceleration.z - g| > 5 m/s^2, and the lowest
    linear_acceleration.z (m/s^2), read back with mcap_ros2."""
    import warnings

    from mcap_ros2.reader import read_ros2_messages

    from floating_bridge_twin.core.homogeneous import GRAVITY
    from floating_bridge_twin.io.contract import TOPIC_IMU
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)
        az = [m.ros_msg.linear_acceleration.z
              for m in read_ros2_messages(str(bag), topics=['/' + TOPIC_IMU])]
    return sum(abs(a - GRAVITY) > 5.0 for a in az), min(az)


def make_one(name: str, config: Path, out: Path) -> tuple[list[str], str]:
    """Make bag ``name`` of scenario ``config`` in ``out``; its bags/sensors.md paragraph and
    table rows."""
    bag = out / f'{name}.mcap'
    s = make_sensor_bag(config, bag, sensors=SENSORS, gnss='', rate_hz=RATE_HZ,
                        seed=zlib.crc32(name.encode()), truth=truth_text(config),
                        truth_rate_hz=TRUTH_RATE_HZ, force=True)
    lay = s['sensors']
    shocks, a_min = _shocks(bag)
    csv = Path(s['truth_csv'])
    counts = ' / '.join(f'{s["counts"].get(t, 0)}' for t in
                        ('vehicle/speed', 'vehicle/position', 'bridge/pontoon_imu'))
    md = [
        f'`{bag.name}`: scenario `msg_config/{config.name}`, truth `{s["truth"]}`',
        f'(hinge play x {PLAY_FACTOR:g}, vehicle mass {MASS_KG / 1000:g} t against the scenario\'s 50 t,',
        f'{SPEED_M_S:g} m/s entering the bridge 2 s after the start), {s["duration_s"]:.2f} s. IMUs on pontoons',
        f'{", ".join(str(k) for k in lay["imu_pontoons"])} at {lay["rate_hz"]:g} Hz on `/bridge/pontoon_imu`',
        f'(noise {lay["accel_noise_m_s2"]:g} m/s^2 and {lay["gyro_noise_rad_s"]:g} rad/s, stamp jitter '
        f'{lay["timestamp_jitter_s"] * 1e3:g} ms, no bias, no dropouts),',
        '`/vehicle/speed` and `/vehicle/position` as the vehicle bags (README.md here), no',
        f'`/vehicle/mass`; seed {s["seed"]} (CRC-32 of the name). Time base 2025-01-01T00:00:00Z = t 0 s.',
        f'The truth is `{csv.name}` (`t, vehicle_x, node_0..node_15`, s and m, node',
        f'displacements above the unloaded equilibrium, {TRUTH_RATE_HZ:g} rows per second). The bag\'s',
        'MCAP metadata record `floating_bridge_twin.sensor_bag` holds every generator parameter.',
        'Readings are point samples of the solver step: where a sample falls on the step of a',
        'hinge reaching its stop or of the vehicle crossing a hinge (an impulse), it reads the',
        f'impulse / dt: {shocks} of the IMU readings are more than 5 m/s^2 off g, the lowest',
        f'`linear_acceleration.z` is {a_min:.1f} m/s^2.',
        '',
    ]
    rows = (f'| `{bag.name}` | `{config.name}` | {counts} | {s["size_bytes"]} B |\n'
            f'| `{csv.name}` | | {TRUTH_RATE_HZ:g} rows/s | {csv.stat().st_size} B |')
    print(f'{bag}  {s["size_bytes"]} B  {csv}  {csv.stat().st_size} B  {counts} msgs  '
          f'truth run {s["wall_time_s"]:.1f} s', flush=True)
    return md, rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', type=Path, default=REPO / 'bags', help='output directory')
    ap.add_argument('--only', choices=[n for n, _ in BAGS],
                    help='make this bag only (bags/sensors.md is not rewritten)')
    args = ap.parse_args(argv)
    head = [
        '# Pontoon-sensor bags',
        '',
        'Generated by `scripts/make_sensor_bags.py` with `floating-bridge-twin make-sensor-bag`',
        '(deterministic); do not edit by hand. Twin experiments: the measurements a truth',
        'that differs from the scenario would give, for the estimator to recover it. One bag',
        'per water model, each for the twin of its scenario: feed `sensors_50t_06ms.mcap` to',
        '`reference_50t_coefficients.yaml`, `sensors_50t_06ms_bem.mcap` to the default',
        '`reference_50t.yaml`.',
        '',
    ]
    body, table = [], ['| file | scenario | speed / position / IMU messages | size |',
                       '|---|---|---|---|']
    for name, config in BAGS:
        if args.only and name != args.only:
            continue
        md, rows = make_one(name, config, args.out)
        body += md
        table.append(rows)
    if not args.only:
        (args.out / Path('bags/sensors.md').name).write_text('\n'.join(head + body + table + ['']),
                                                            encoding='utf-8')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
