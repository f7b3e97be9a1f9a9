"""The rules by which the twin accepts or rejects a vehicle input (pure: no rclpy).

Every input on ``vehicle/speed``, ``vehicle/position`` and ``vehicle/mass`` (from
topics or from an input bag) goes through :class:`InputGuard` before it reaches the
:class:`~floating_bridge_twin.io.bag_input.VehicleTracker`. A rejected input is dropped
(never clamped: a wrong value is not made plausible), counted under its reason and
kept as the last rejection, which the node reports on ``diagnostics``.

Rules (SI units):

- ``vehicle/speed``: finite (``nonfinite``); ``|v| <= MAX_SPEED_M_S`` = 50 m/s
  (``out_of_range``).
- ``vehicle/mass``: finite; ``0 < m <= MAX_MASS_KG`` = 500 t (``out_of_range``).
- ``vehicle/position``:
  - ``header.frame_id`` is the twin's ``frame_id`` (default ``'bridge'``) or empty
    (``wrong_frame``);
  - ``point.x`` finite; within ``OFF_BRIDGE_MARGIN_M`` = 200 m of the bridge
    (``-200 m <= x <= L + 200 m``; ``out_of_range``);
  - stamp not later than the node clock + ``MAX_FUTURE_S`` = 0.5 s
    (``future_stamp``) and not older than the node clock - ``stale_after_s``
    (``stale_stamp``: a fix stamped on another clock, e.g. a bag's recorded time
    played to a wall-clock twin, would be dead-reckoned over the difference: 2 years
    at 10 m/s put the vehicle 6e8 m away);
  - stamp not earlier than the last accepted fix's (``out_of_order``; a stamp
    equal to it is accepted);
  - while the track is fresh (last accepted fix less than ``stale_after_s`` before
    this stamp), ``|x - x_predicted| <= JUMP_TOL_M + JUMP_SPEED_M_S * dt`` with
    ``x_predicted`` the tracker's dead-reckoned position at the stamp and ``dt``
    the time since the last fix: 2 m of slack (GNSS noise is ~0.05 m) plus 5 m/s
    of unexplained speed (``jump``). After ``stale_after_s`` without an accepted
    fix the next one restarts the track (a relocated or new vehicle is followed
    again, not rejected for ever), and so does a fix off the deck (``x < 0`` or
    ``x > L``) after an accepted fix off the deck: a vehicle that has left the bridge
    and the next one on the approach, or a looped bag (``play --loop``) starting
    over; no vehicle is on the deck on either side of that jump, so restarting there
    cannot misplace a load.
- an input received while the node clock is 0 (``use_sim_time`` before the first
  ``/clock``) waits for the first tick and is taken as received then (up to
  ``runtime.twin.PRE_CLOCK_MAX`` of them); beyond that it is ``no_clock``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from floating_bridge_twin.io.contract import FRAME_ID

__all__ = ['InputGuard', 'Rejection', 'MAX_SPEED_M_S', 'MAX_MASS_KG', 'OFF_BRIDGE_MARGIN_M',
           'MAX_FUTURE_S', 'JUMP_TOL_M', 'JUMP_SPEED_M_S', 'REASONS']

MAX_SPEED_M_S = 50.0
MAX_MASS_KG = 500_000.0
OFF_BRIDGE_MARGIN_M = 200.0
MAX_FUTURE_S = 0.5
JUMP_TOL_M = 2.0
JUMP_SPEED_M_S = 5.0
REASONS = ('nonfinite', 'out_of_range', 'wrong_frame', 'future_stamp', 'stale_stamp',
           'out_of_order', 'jump', 'no_clock')


@dataclass(frozen=True)
class Rejection:
    """One rejected input: topic, reason (one of :data:`REASONS`), human detail, time (ns)."""

    topic: str
    reason: str
    detail: str
    t_ns: int


@dataclass
class InputGuard:
    """Checks inputs against the rules above and counts the rejections.

    :param bridge_length_m: deck length (m), for the off-bridge rule.
    :param stale_after_s: a track older than this (s) is restarted by the next fix.
    :param frame_id: the frame positions must be in (or empty).
    """

    bridge_length_m: float
    stale_after_s: float
    frame_id: str = FRAME_ID
    counts: dict = field(default_factory=dict)      #: (topic, reason) -> rejections
    last: Rejection | None = None

    def _reject(self, topic: str, reason: str, detail: str, t_ns: int) -> str:
        self.counts[(topic, reason)] = self.counts.get((topic, reason), 0) + 1
        self.last = Rejection(topic, reason, detail, int(t_ns))
        return reason

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def check_clock(self, topic: str, t_ns: int) -> str:
        """'' if the node clock runs (``t_ns`` > 0 ns), else ``no_clock`` (counted)."""
        if t_ns <= 0:
            return self._reject(topic, 'no_clock', 'received before the node clock runs '
                                '(use_sim_time and no /clock yet)', t_ns)
        return ''

    def check_speed(self, topic: str, v_m_s: float, t_ns: int) -> str:
        """'' if the speed (m/s) is accepted, else the reason (counted)."""
        if not math.isfinite(v_m_s):
            return self._reject(topic, 'nonfinite', f'speed {v_m_s!r} m/s', t_ns)
        if abs(v_m_s) > MAX_SPEED_M_S:
            return self._reject(topic, 'out_of_range',
                                f'speed {v_m_s:g} m/s beyond +-{MAX_SPEED_M_S:g} m/s', t_ns)
        return ''

    def check_mass(self, topic: str, m_kg: float, t_ns: int) -> str:
        """'' if the mass (kg) is accepted, else the reason (counted)."""
        if not math.isfinite(m_kg):
            return self._reject(topic, 'nonfinite', f'mass {m_kg!r} kg', t_ns)
        if not 0.0 < m_kg <= MAX_MASS_KG:
            return self._reject(topic, 'out_of_range',
                                f'mass {m_kg:g} kg not in (0, {MAX_MASS_KG:g}] kg', t_ns)
        return ''

    def check_position(self, topic: str, x_m: float, frame_id: str, stamp_ns: int,
                       now_ns: int, *, last_fix_ns: int | None,
                       predicted_x_m: float, last_fix_x_m: float = math.nan) -> str:
        """'' if the fix is accepted, else the reason (counted).

        :param x_m: ``point.x`` (m along the deck); ``stamp_ns`` its header stamp and
            ``now_ns`` the node clock (ns); ``last_fix_ns`` the stamp of the last accepted
            fix (None: none yet) and ``predicted_x_m`` the tracker's dead-reckoned
            position at ``stamp_ns`` (m; NaN when no track); ``last_fix_x_m`` the last
            accepted fix's x (m; NaN: unknown).
        """
        if frame_id not in ('', self.frame_id):
            return self._reject(topic, 'wrong_frame',
                                f'frame {frame_id!r}, expected {self.frame_id!r}', now_ns)
        if not math.isfinite(x_m):
            return self._reject(topic, 'nonfinite', f'x {x_m!r} m', now_ns)
        lo, hi = -OFF_BRIDGE_MARGIN_M, self.bridge_length_m + OFF_BRIDGE_MARGIN_M
        if not lo <= x_m <= hi:
            return self._reject(topic, 'out_of_range',
                                f'x {x_m:g} m outside [{lo:g}, {hi:g}] m', now_ns)
        ahead_s = (stamp_ns - now_ns) * 1e-9
        if now_ns > 0 and ahead_s > MAX_FUTURE_S:
            return self._reject(topic, 'future_stamp',
                                f'stamp {ahead_s:.3f} s ahead of the node clock '
                                f'(limit {MAX_FUTURE_S:g} s)', now_ns)
        if now_ns > 0 and -ahead_s > self.stale_after_s:
            return self._reject(topic, 'stale_stamp',
                                f'stamp {-ahead_s:.6g} s behind the node clock (limit '
                                f'stale_after_s = {self.stale_after_s:g} s; a bag played '
                                'with its own time to a wall-clock twin?)', now_ns)
        if last_fix_ns is None:
            return ''
        dt_s = (stamp_ns - last_fix_ns) * 1e-9
        if dt_s < 0.0:
            return self._reject(topic, 'out_of_order',
                                f'stamp {-dt_s:.3f} s before the last accepted fix', now_ns)
        if dt_s < self.stale_after_s and math.isfinite(predicted_x_m) and not (
                self._off_deck(x_m) and self._off_deck(last_fix_x_m)):
            err = abs(x_m - predicted_x_m)
            tol = JUMP_TOL_M + JUMP_SPEED_M_S * dt_s
            if err > tol:
                return self._reject(topic, 'jump',
                                    f'x {x_m:.2f} m is {err:.2f} m from the predicted '
                                    f'{predicted_x_m:.2f} m after {dt_s:.3f} s (limit '
                                    f'{tol:.2f} m)', now_ns)
        return ''

    def _off_deck(self, x_m: float) -> bool:
        """x (m) is a known position before the left end or past the right end."""
        return math.isfinite(x_m) and (x_m < 0.0 or x_m > self.bridge_length_m)
