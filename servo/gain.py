"""The adaptive gain of eq. 3.5 and the continuity term of ViSP's ``computeControlLaw(t)``.

.. math::

    \\lambda(x) = a\\,e^{-b x} + c,\\qquad a = \\lambda_0 - \\lambda_\\infty,\\;
    c = \\lambda_\\infty,\\; b = \\lambda'_0 / a

evaluated, as ViSP's ``vpServo`` does, on ``x = ||J+ e||_inf`` (the infinity norm of the
joint-space primary task ``e1 = J+ e``), not on ``||e||`` as the thesis's formula suggests.

ViSP's ``vpAdaptiveGain::initStandard`` sets ``b = slope / a`` whatever the sign of ``a``
(``b = 0`` when ``|a| <= eps``, a constant gain). For ``a > 0`` the gain falls from
``lambda_0`` to ``lambda_inf`` with ``lambda'(0) = -slope``. For ``a < 0`` -- every setting
the thesis reports, e.g. (0.02, 0.07, 3) -- ``b < 0`` and ``a exp(|b| x)`` runs to minus
infinity: the gain crosses zero at ``x* = ln(c / |a|) / |b|`` (0.0056 for the thesis's
values) and the servo would push *away* from the goal beyond it. ``semantics="visp"``
reproduces that exactly; ``semantics="monotone"`` (default) takes ``b = slope / |a|``, so
the gain rises from ``lambda_0`` to ``lambda_inf`` with ``lambda'(0) = +slope``, which is
what the thesis describes (low gain near the goal against oscillation, higher far away).
"""

from __future__ import annotations

import math

import numpy as np

from servo.config import AdaptiveGainConfig

_EPS = np.finfo(float).eps


def visp_adaptive_gain(
    x: float | np.ndarray, gain_at_zero: float, gain_at_infinity: float, slope_at_zero: float
) -> float | np.ndarray:
    """ViSP's ``vpAdaptiveGain(l0, linf, slope).value(x)``, bit for bit in double precision.

    ``a = l0 - linf``; ``b = 0 if |a| <= eps else slope / a``; ``c = linf``;
    ``lambda(x) = a exp(-b x) + c``.
    """
    a = gain_at_zero - gain_at_infinity
    b = 0.0 if abs(a) <= _EPS else slope_at_zero / a
    return a * np.exp(-b * np.asarray(x, dtype=float)) + gain_at_infinity


class AdaptiveGain:
    """``lambda(x) = a exp(-b x) + c`` with the semantics chosen in the config.

    Call it with a scalar ``x >= 0`` or with a vector (then ``x = ||vector||_inf``, ViSP's
    ``operator()(vpColVector)``).
    """

    def __init__(self, config: AdaptiveGainConfig) -> None:
        self.config = config
        a = self.config.gain_at_zero - self.config.gain_at_infinity
        if abs(a) <= _EPS:
            b = 0.0
        elif self.config.semantics == "visp":
            b = self.config.slope_at_zero / a
        else:
            b = self.config.slope_at_zero / abs(a)
        self.a = a  # [1/s]
        self.b = b  # [1/unit of x]
        self.c = self.config.gain_at_infinity  # [1/s]

    def value(self, x: float) -> float:
        """``lambda(x)`` [1/s] for a scalar ``x``; overflows to ``-inf`` / ``+inf`` as ViSP's
        double arithmetic does (``exp`` of a large argument is ``inf`` in IEEE 754)."""
        try:
            grown = math.exp(-self.b * float(x))
        except OverflowError:  # Python's math raises where C returns HUGE_VAL
            grown = math.inf
        return float(self.a * grown + self.c)

    def __call__(self, x: float | np.ndarray) -> float:
        """``lambda(x)``, or ``lambda(||x||_inf)`` for a vector."""
        arr = np.asarray(x, dtype=float)
        xs = float(np.max(np.abs(arr))) if arr.ndim else float(arr)
        return self.value(xs)

    @property
    def zero_crossing(self) -> float:
        """Smallest ``x >= 0`` with ``lambda(x) = 0`` (``inf`` when the gain stays positive).

        Finite only for ViSP semantics with ``a < 0 < c``: ``x* = ln(c / |a|) / |b|``.
        """
        if self.b >= 0 or self.a >= 0:
            return math.inf
        if self.c <= 0:
            return 0.0
        return math.log(self.c / abs(self.a)) / abs(self.b)

    @property
    def is_positive(self) -> bool:
        """True when ``lambda(x) > 0`` for every ``x >= 0``."""
        lo = min(self.config.gain_at_zero, self.config.gain_at_infinity)
        return math.isinf(self.zero_crossing) and lo > 0


def continuity_term(gain: float, e1_initial: np.ndarray, t: float, mu: float = 4.0) -> np.ndarray:
    """The velocity-continuity term of ViSP's ``computeControlLaw(t)`` (Mansard 2007, eq. 17).

    .. math:: \\dot q = -\\lambda J^+ e + \\lambda\\, e_1(0)\\, e^{-\\mu t}

    returns ``lambda * e1(0) * exp(-mu t)``: at ``t = 0`` it cancels the primary command, so
    the velocity starts from zero and joins the exponential law with time constant ``1/mu``.
    ``t`` [s] is simulation time since the task started.
    """
    return gain * np.asarray(e1_initial, dtype=float) * math.exp(-mu * max(float(t), 0.0))
