"""The node's deflection-wave speed: eigen-analysis for short bridges, dispersion for long."""

import math

import pytest

from floating_bridge_twin.analysis.linear import analyse, phase_speed
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.runtime.wave_detector import WaveDetector


def test_long_bridge_uses_dispersion_close_to_eigen():
    """Above EIGEN_MAX_PONTOONS the speed is the infinite chain's least phase speed (band
    edge), which lies within 5 % of the finite bridge's eigen-analysis at the switch-over;
    below it, the eigen-analysis value itself is used."""
    n = WaveDetector.EIGEN_MAX_PONTOONS
    short = BridgeModel(pontoons=n)
    long = BridgeModel(pontoons=n + 1)
    d = WaveDetector(0.05, 0.15, 30.0)
    c_eig = analyse(short)['wave_speed_m_s']
    assert d.wave_speed_m_s(short) == pytest.approx(c_eig)
    c_long = d.wave_speed_m_s(long)
    assert c_long == pytest.approx(phase_speed(long, math.pi / long.pontoon_length))
    assert abs(c_long - c_eig) / c_eig < 0.05
