"""A parameter vector blended linearly from its old to a new value: reconfiguration without a jump.

The controller changes its gains and tracking point this way when the supervisor
applies a configuration, so the commanded wrench stays continuous.
"""

import math

import numpy as np
from numpy.typing import ArrayLike


class LinearBlend:
    """A parameter vector that moves linearly from its old to a new value over ``duration``.

    Time is the caller's (sim time, s). A change arriving mid-blend starts from
    the value in effect then, so the output is continuous whatever the changes.
    """

    def __init__(self, value: ArrayLike, duration: float):
        self._from = np.array(value, dtype=float)
        self._to = self._from.copy()
        self._t0 = -math.inf
        self.duration = float(duration)

    def set(self, value: ArrayLike, now: float) -> None:
        """Blend to ``value`` starting at time ``now`` s."""
        self._from = self.value(now)
        self._to = np.array(value, dtype=float)
        self._t0 = float(now)

    def value(self, now: float) -> np.ndarray:
        """Value in effect at time ``now`` s."""
        if self.duration <= 0 or now - self._t0 >= self.duration:
            return self._to.copy()
        s = max((float(now) - self._t0) / self.duration, 0.0)
        return self._from + s * (self._to - self._from)

    @property
    def target(self) -> np.ndarray:
        """The value being blended to."""
        return self._to.copy()

    def settled(self, now: float) -> bool:
        """True when the blend has reached its target at ``now``."""
        return self.duration <= 0 or float(now) - self._t0 >= self.duration
