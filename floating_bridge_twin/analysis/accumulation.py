"""Accumulation: the largest upward displacement of a node before the vehicle reaches it.

The quantity the source measures and the twin warns on (docs/physics.md section 8);
shared by the offline crossing, the detector and the prediction.
"""

from __future__ import annotations

import numpy as np

__all__ = ['AccumulationTracker']


class AccumulationTracker:
    """Per-node accumulation, min and max over a run (docs/physics.md section 8).

    ``update(disp (N+1,) m, vehicle_x m)``: a node's accumulation is the largest
    upward displacement seen while the vehicle's front had not reached it.
    """

    def __init__(self, n_nodes: int, pontoon_length_m: float, footprint_m: float = 0.0):
        self.node_x = np.arange(n_nodes) * pontoon_length_m
        self.half_footprint = 0.5 * footprint_m
        self.accumulation = np.zeros(n_nodes)
        self.minimum = np.full(n_nodes, np.inf)
        self.maximum = np.full(n_nodes, -np.inf)
        self.accumulation_time = np.full(n_nodes, np.nan)

    def update(self, disp: np.ndarray, vehicle_x_m: float, t_s: float) -> None:
        np.minimum(self.minimum, disp, out=self.minimum)
        np.maximum(self.maximum, disp, out=self.maximum)
        ahead = self.node_x > vehicle_x_m + self.half_footprint
        better = ahead & (disp > self.accumulation)
        self.accumulation[better] = disp[better]
        self.accumulation_time[better] = t_s
