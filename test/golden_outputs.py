"""Golden outputs: what the twin computes, recorded so a restructuring can prove it changed nothing.

Two kinds of output are recorded in ``test/data/golden.json``:

- the ``simulate`` summary of the bundled reference scenarios under the coefficient
  water model (``msg_config/reference_*_coefficients.yaml``, recorded under the names
  ``reference_*.yaml``), with the wall-clock fields (``wall_time_s``,
  ``real_time_factor``) removed;
- the bag-fed twin: the ROS node run in lock-step sim time on the bundled default bag
  (``make demo``'s run, on ``TWIN_BAG``, with ``TWIN_CONFIG``), its ``bridge/node_displacements`` read back from the MCAP
  recording with rosbags: count, shape, SHA-256 of the float64 bytes, min and max (m).

Regenerate only when a change of the physics is intended, and say so in the commit:

    .venv/bin/python test/golden_outputs.py --write
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = Path(__file__).resolve().parent / 'data' / 'golden.json'
#: recorded name -> the scenario file run: the coefficient-model reference scenarios (the
#: bundled reference_*.yaml default to hydro.model: bem since docs/validation.md section 0;
#: these golden figures stay those of the coefficient model, one key away)
SCENARIOS = {'reference_50t.yaml': 'reference_50t_coefficients.yaml',
             'reference_135t.yaml': 'reference_135t_coefficients.yaml'}
#: the scenario of the bag-fed twin (the node's default is the bem reference_50t.yaml)
TWIN_CONFIG = 'reference_50t_coefficients.yaml'
#: The bag the twin is fed: the fast heavy crossing (hinges at their stops, WARN), 12 s of sim time.
TWIN_BAG = 'crossing_50t_15ms.mcap'
WALL_KEYS = ('wall_time_s', 'real_time_factor')


def simulate_summaries() -> dict:
    """``simulate`` summary (JSON-ready dict) per bundled scenario, wall-clock fields removed."""
    from floating_bridge_twin.cli.main import main as cli_main
    import contextlib
    import io
    out = {}
    for name, file in SCENARIOS.items():
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = cli_main(['simulate', str(ROOT / 'msg_config' / file)])
        assert rc == 0, f'simulate {name} exited {rc}'
        summary = json.loads(buf.getvalue())
        for key in WALL_KEYS:
            summary['run'].pop(key)
        summary['run'].pop('config')
        out[name] = summary
    return out


def twin_displacements(bag: Path | None = None) -> dict:
    """Displacement digest (m) of the lock-step bag-fed twin, read back with rosbags."""
    from rosbags.highlevel import AnyReader
    from floating_bridge_twin.ros import lockstep
    bag = Path(bag) if bag is not None else ROOT / 'bags' / TWIN_BAG
    with tempfile.TemporaryDirectory() as tmp:
        health = lockstep.run_lockstep(bag, Path(tmp), config=ROOT / 'msg_config' / TWIN_CONFIG)
        rows = []
        with AnyReader([Path(health['recording'])]) as reader:
            conns = [c for c in reader.connections if c.topic.endswith('bridge/node_displacements')]
            for conn, _t, raw in reader.messages(connections=conns):
                rows.append(np.asarray(reader.deserialize(raw, conn.msgtype).data, dtype=np.float64))
    disp = np.ascontiguousarray(np.vstack(rows))
    return {'bag': bag.name, 'messages': int(disp.shape[0]), 'shape': list(disp.shape),
            'steps': int(health['steps']),
            'sha256': hashlib.sha256(disp.tobytes()).hexdigest(),
            'min_m': float(disp.min()), 'max_m': float(disp.max()),
            'last_row_m': [float(v) for v in disp[-1]]}


def golden() -> dict:
    return {'simulate': simulate_summaries(), 'twin': twin_displacements()}


if __name__ == '__main__':
    if sys.argv[1:] != ['--write']:
        sys.exit('usage: python test/golden_outputs.py --write')
    sys.path.insert(0, str(ROOT))
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    GOLDEN.write_text(json.dumps(golden(), indent=1, sort_keys=True) + '\n')
    print(f'wrote {GOLDEN}')
