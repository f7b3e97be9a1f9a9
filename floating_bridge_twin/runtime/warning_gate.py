"""When the wave warning may not say OK: the vehicle's state is unknown, rejected or implausible.

The detector assesses the deck around the vehicle the twin simulates; that assessment is
only worth publishing as OK / WARN / ERROR if the vehicle is where the twin thinks it is.
:func:`vehicle_state_problem` is the gate the twin applies before composing the warning
(pure: no rclpy). It returns the input topic at fault and the reason when

- the latest message on ``vehicle/position``, ``vehicle/speed`` or ``vehicle/mass`` was
  rejected by the input guard (the twin runs on an older value than the vehicle sent);
- no ``vehicle/position`` fix has been accepted yet (the vehicle's state is unknown);
- the dead-reckoned vehicle is outside every plausible range: x not finite or more than
  :data:`~floating_bridge_twin.runtime.input_guard.OFF_BRIDGE_MARGIN_M` from the deck,
  or the speed not finite or above :data:`~floating_bridge_twin.runtime.input_guard.MAX_SPEED_M_S`
  (the ranges the guard accepts inputs in);

and None when the warning may show the assessed level. The twin then publishes STALE
with that reason (the inputs' ages, :meth:`Twin._stale_inputs`, are the other STALE rule).
"""

from __future__ import annotations

import math
from typing import Mapping

from floating_bridge_twin.io.contract import TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED
from floating_bridge_twin.runtime.input_guard import (MAX_SPEED_M_S, OFF_BRIDGE_MARGIN_M,
                                                      Rejection)

__all__ = ['vehicle_state_problem', 'stale_inputs', 'stale_message']


def vehicle_state_problem(*, has_vehicle: bool, x_m: float, speed_m_s: float,
                          bridge_length_m: float,
                          last_rejected: Mapping[str, Rejection | None]
                          ) -> tuple[str, str] | None:
    """(topic, reason) why the vehicle state cannot back an OK, or None.

    :param has_vehicle: a position fix has been accepted (the tracker has a track).
    :param x_m: the dead-reckoned vehicle position (m along the deck) now.
    :param speed_m_s: the vehicle speed the twin uses now (m/s).
    :param bridge_length_m: deck length L (m).
    :param last_rejected: per input topic, the rejection of its latest message, or None
        when its latest message was accepted (or none came).
    """
    for topic in (TOPIC_POSITION, TOPIC_SPEED, TOPIC_MASS):
        r = last_rejected.get(topic)
        if r is not None:
            return topic, f'latest {topic} rejected ({r.reason}: {r.detail})'
    if not has_vehicle:
        return TOPIC_POSITION, f'vehicle state unknown: no {TOPIC_POSITION} fix accepted yet'
    lo, hi = -OFF_BRIDGE_MARGIN_M, bridge_length_m + OFF_BRIDGE_MARGIN_M
    if not (math.isfinite(x_m) and lo <= x_m <= hi):
        return TOPIC_POSITION, (f'vehicle x {x_m:.6g} m (dead-reckoned) outside the plausible '
                                f'[{lo:g}, {hi:g}] m')
    if not (math.isfinite(speed_m_s) and abs(speed_m_s) <= MAX_SPEED_M_S):
        return TOPIC_SPEED, (f'vehicle speed {speed_m_s:.6g} m/s outside the plausible '
                             f'+-{MAX_SPEED_M_S:g} m/s')
    return None


def stale_inputs(last_input_ns: Mapping[str, int | None], first_tick_ns: int | None,
                 now_ns: int, stale_after_s: float) -> list[str]:
    """The inputs (speed, position) with no accepted message for more than
    ``stale_after_s`` (s) at clock time ``now_ns`` (ns), counted from the first tick
    (``first_tick_ns``) when none has come yet; ``last_input_ns``: topic -> clock time
    (ns) of its last accepted message, or None."""
    out = []
    for t in (TOPIC_SPEED, TOPIC_POSITION):
        since = last_input_ns[t]
        if since is None:
            since = first_tick_ns
        if since is not None and (now_ns - since) * 1e-9 > stale_after_s:
            out.append(t)
    return out


def stale_message(stale: list, problem: tuple | None, last_input_ns: Mapping[str, int | None],
                  now_ns: int, stale_after_s: float, assessment_message: str) -> str:
    """The STALE warning's message: the twin cannot know what the vehicle meets
    (``stale`` inputs with their ages, and/or the gate's ``problem`` (topic, reason))."""
    why = []
    if stale:
        ages = []
        for t in stale:
            last = last_input_ns[t]
            ages.append(f'{t} ' + ('never accepted' if last is None else
                                   f'{(now_ns - last) * 1e-9:.1f} s old'))
        why.append(f"STALE inputs ({', '.join(ages)}; limit {stale_after_s:g} s)")
    if problem is not None:
        why.append(f'STALE vehicle state: {problem[1]}')
    return ('; '.join(why) + '; simulating with the last known vehicle state; '
            f'last assessment: {assessment_message}')
