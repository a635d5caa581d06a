"""Trapezoidal step generator of the simulated firmware: decides how many steps to emit each control tick."""

from __future__ import annotations

import math


class Motion:
    """Point-to-point trapezoidal moves in steps (the plant integrates the emitted steps)."""

    def __init__(self) -> None:
        self.active = False
        self._pos_f = 0.0  # commanded position in steps (float)
        self._pos_i = 0  # steps emitted so far, as a position
        self._target = 0.0
        self._v = 0.0  # speed magnitude, steps/s
        self._vmax = 0.0
        self._accel = 0.0

    @property
    def direction(self) -> int:
        """+1 moving down, -1 moving up, 0 stopped."""
        if not self.active:
            return 0
        return 1 if self._target > self._pos_f else -1

    def reset(self, position_steps: int) -> None:
        """Stop and set the position (homing zeroes it)."""
        self.active = False
        self._v = 0.0
        self._pos_f = float(position_steps)
        self._pos_i = position_steps

    def start(self, target_steps: int, speed_steps_s: float, accel_steps_s2: float) -> None:
        """Move from the current position to target_steps, starting from rest."""
        self._target = float(target_steps)
        self._vmax = max(speed_steps_s, 1.0)
        self._accel = max(accel_steps_s2, 1.0)
        self._v = 0.0
        self.active = self._target != self._pos_f

    def stop(self) -> None:
        """Stop at once (no ramp): the safe state and the homing switch."""
        self.active = False
        self._v = 0.0
        self._pos_f = float(self._pos_i)

    def tick(self, dt_s: float) -> int:
        """Steps to emit in this tick (signed, + = down)."""
        if not self.active:
            return 0
        d = self._target - self._pos_f
        dist = abs(d)
        a = self._accel
        v = self._v
        v = max(v - a * dt_s, a * dt_s) if v * v >= 2.0 * a * dist else min(v + a * dt_s, self._vmax)
        self._v = v
        step = v * dt_s
        if step >= dist:
            self._pos_f = self._target
            self.active = False
            self._v = 0.0
        else:
            self._pos_f += step if d > 0 else -step
        new_i = math.floor(self._pos_f + 0.5)
        n = new_i - self._pos_i
        self._pos_i = new_i
        return n
