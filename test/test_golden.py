"""Behaviour is unchanged: today's outputs equal the recorded golden ones bit for bit.

Proves that a restructuring (or any change not meant to touch the physics) leaves
the ``simulate`` summaries of the bundled scenarios and the displacements of the
bag-fed twin exactly as recorded in ``test/data/golden.json`` (see
``test/golden_outputs.py`` for what is recorded and how to regenerate it).
"""

import json

import pytest

import golden_outputs as g


@pytest.fixture(scope='module')
def recorded():
    return json.loads(g.GOLDEN.read_text())


def test_simulate_summaries_are_bit_identical(recorded):
    """Every float of every scenario's summary (JSON repr round-trips float64 exactly)."""
    now = g.simulate_summaries()
    assert sorted(now) == sorted(recorded['simulate'])
    for name, summary in now.items():
        assert summary == recorded['simulate'][name], name


def test_bag_fed_twin_displacements_are_bit_identical(recorded):
    """The recorded node displacements of the lock-step twin on the default bag hash equal."""
    now = g.twin_displacements()
    want = recorded['twin']
    assert (now['messages'], now['shape'], now['steps']) == \
        (want['messages'], want['shape'], want['steps'])
    assert now['last_row_m'] == want['last_row_m']
    assert (now['min_m'], now['max_m']) == (want['min_m'], want['max_m'])
    assert now['sha256'] == want['sha256']
