"""Reference trajectory and load model of the paper's Section 5, as values of time.

``y_r = 2 sin(pi/4 t)`` m for leg 1 and the load-force compensation model
``F_L = 6000 sin(pi/4 t)`` N. Both are `Sinusoid` instances: a frozen amplitude, angular
frequency and phase, evaluated (with derivatives) at a time given as an argument: on arrays
(`Sinusoid.value`, `Sinusoid.derivative`) or, in the controller's cycle, on one float
(`Sinusoid.value_at`, `Sinusoid.derivative_at`: the same operations with `math.sin`, without
numpy's per-call overhead).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hil.errors import ConfigError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Sinusoid:
    """``a sin(w t + phi) + offset``.

    Attributes
    ----------
    amplitude : float
        ``a``, in the signal's unit (m for a stroke, N for a force).
    omega_rad_s : float
        ``w``, rad/s (>= 0).
    phase_rad : float
        ``phi``, rad.
    offset : float
        Constant added, signal's unit.
    """

    amplitude: float
    omega_rad_s: float
    phase_rad: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega_rad_s", "phase_rad", "offset"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"Sinusoid.{name}: must be finite, got {getattr(self, name)}")
        if self.omega_rad_s < 0:
            raise ConfigError(f"Sinusoid.omega_rad_s: must be >= 0, got {self.omega_rad_s}")

    def value(self, t_s: ArrayLike) -> FloatArray:
        """The signal at ``t_s`` (s)."""
        t = np.asarray(t_s, dtype=float)
        out: FloatArray = self.amplitude * np.sin(self.omega_rad_s * t + self.phase_rad)
        return out + self.offset

    def derivative(self, t_s: ArrayLike, order: int = 1) -> FloatArray:
        """The ``order``-th time derivative at ``t_s`` (unit per s^order)."""
        if order < 0:
            raise ConfigError(f"order: must be >= 0, got {order}")
        if order == 0:
            return self.value(t_s)
        t = np.asarray(t_s, dtype=float)
        w = self.omega_rad_s
        out: FloatArray = (
            self.amplitude * w**order * np.sin(w * t + self.phase_rad + order * np.pi / 2)
        )
        return out

    def value_at(self, t_s: float) -> float:
        """`value` at one time ``t_s`` (s), as a Python float.

        The same operations in the same order with `math.sin`, equal to ``float(value(t_s))``
        (tests/controller/test_reference.py).
        """
        return self.amplitude * math.sin(self.omega_rad_s * t_s + self.phase_rad) + self.offset

    def derivative_at(self, t_s: float, order: int = 1) -> float:
        """`derivative` at one time ``t_s`` (s), as a Python float (see `value_at`)."""
        if order < 0:
            raise ConfigError(f"order: must be >= 0, got {order}")
        if order == 0:
            return self.value_at(t_s)
        w = self.omega_rad_s
        return self.amplitude * w**order * math.sin(w * t_s + self.phase_rad + order * math.pi / 2)

    def rate_at(self, t_s: float) -> float:
        """``derivative_at(t_s)`` (the first derivative, unit per s) without its order checks.

        The same operations: ``w**1`` is ``w`` and ``1 * pi / 2`` is ``pi / 2`` exactly, so
        the result is equal (tests/controller/test_reference.py).
        """
        w = self.omega_rad_s
        return self.amplitude * w * math.sin(w * t_s + self.phase_rad + math.pi / 2)

    def derivatives(self, t_s: ArrayLike, n: int = 3) -> FloatArray:
        """Value and the first ``n`` derivatives, stacked on a new last axis (shape (..., n+1))."""
        return np.stack([self.derivative(t_s, k) for k in range(n + 1)], axis=-1)


#: Leg 1 stroke reference of Section 5, m.
PAPER_REFERENCE = Sinusoid(amplitude=2.0, omega_rad_s=math.pi / 4)
#: Load-force compensation model of Section 5, N.
PAPER_LOAD = Sinusoid(amplitude=6000.0, omega_rad_s=math.pi / 4)
