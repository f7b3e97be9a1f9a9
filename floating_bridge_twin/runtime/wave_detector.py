"""The wave-accumulation detector as the running twin calls it (no rclpy).

:class:`WaveDetector` is the analysis detector
(:class:`floating_bridge_twin.analysis.detector.WaveDetector`) with the twin's call
signature; it also reports the ratio of the vehicle speed to the bridge's
deflection-wave speed (:mod:`floating_bridge_twin.analysis.linear`, computed once per model).
"""

from __future__ import annotations

import math

import numpy as np

from floating_bridge_twin.analysis import detector as _detector
from floating_bridge_twin.analysis.detector import Assessment, DetectorConfig
from floating_bridge_twin.core.errors import BridgeTwinError

__all__ = ['WaveDetector']


class WaveDetector(_detector.WaveDetector):
    """The analysis detector with the twin's call signature.

    ``hysteresis`` is ``1 - release_fraction``; ``hold_s`` the hold time (s) before a
    level falls (0 = plain two-threshold hysteresis).
    """

    #: largest bridge (pontoons) whose wave speed comes from the eigen-analysis
    EIGEN_MAX_PONTOONS = 60

    def __init__(self, warn_m: float, error_m: float, lookahead_m: float,
                 hysteresis: float = 0.2, hold_s: float = 0.0):
        super().__init__(DetectorConfig(warn_m, error_m, lookahead_m, hold_s, 1.0 - hysteresis))
        self._wave = (None, math.nan)

    def wave_speed_m_s(self, model) -> float:
        """The bridge's deflection-wave speed (m/s; nan without a stable linear model)."""
        if self._wave[0] is not model:
            from floating_bridge_twin.analysis.linear import analyse, phase_speed
            if model.pontoons > self.EIGEN_MAX_PONTOONS:
                # the eigen-analysis is O(N^3) (seconds at N = 300); for a long bridge use the
                # least phase speed of the infinite chain's dispersion formula (band edge
                # kappa = pi/l): 18.58 m/s against 17.80 from the eigen-analysis at N = 60
                # for the reference pontoons (4 % higher: finite-bridge end modes)
                c = float(phase_speed(model, math.pi / model.pontoon_length))
            else:
                try:
                    c = analyse(model)['wave_speed_m_s']
                except BridgeTwinError:          # no stable linear model: ratio unknown
                    c = None
            self._wave = (model, math.nan if c is None else float(c))
        return self._wave[1]

    def update(self, model, q: np.ndarray, stop_side: np.ndarray, vehicle_x_m: float,
               has_vehicle: bool, kin=None, t_s: float = 0.0,
               speed_m_s: float = math.nan) -> Assessment:
        x = float(vehicle_x_m) if has_vehicle else math.nan
        a = super().update(model, q, stop_side, x, t_s, kin)
        if has_vehicle and math.isfinite(speed_m_s):
            a.wave_speed_ratio = abs(speed_m_s) / self.wave_speed_m_s(model)
        return a
