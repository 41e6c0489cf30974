"""Exact shallow-water dam-break solutions on a horizontal, frictionless bed.

Water at rest, depth h0 for x < x0 and h1 for x > x0, released at t = 0 (Stoker 1957, ch. 10):
- a rarefaction fan between x0 - c0 t and x0 + (u2 - c2) t, where c = (2 c0 - xi)/3, u = 2 (xi + c0)/3,
  xi = (x - x0)/t and c = sqrt(g h);
- a uniform state (h2, u2) up to the bore at x0 + S t (wet bed), which obeys the Rankine-Hugoniot
  conditions  S (h2 - h1) = h2 u2  and  S h2 u2 = h2 u2^2 + g (h2^2 - h1^2)/2,  so that
  S = sqrt(g h2 (h2 + h1) / (2 h1)) and u2 = S (1 - h1/h2);
- continuity of the Riemann invariant u + 2c across the fan:  u2 + 2 c2 = 2 c0.
For a dry bed (h1 = 0, Ritter 1892) the fan reaches the front x0 + 2 c0 t, where h = 0.
Reservoir water and tail water meet at the contact x0 + u2 t, which moves with the flow.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

G = 9.81


@dataclass(frozen=True)
class DamBreak:
    """The exact solution for h0 > h1 >= 0 released at x0; all speeds in m/s."""
    h0: float
    h1: float
    x0: float = 0.0
    g: float = G

    def __post_init__(self):
        if not (self.h0 > 0 and 0 <= self.h1 < self.h0):
            raise ValueError(f"need h0 > h1 >= 0, got h0 = {self.h0}, h1 = {self.h1}")

    @property
    def c0(self) -> float:
        return math.sqrt(self.g * self.h0)

    @property
    def h2(self) -> float:
        """Depth of the uniform state between the fan and the bore (0 for a dry bed)."""
        return intermediate_depth(self.h0, self.h1, self.g) if self.h1 > 0 else 0.0

    @property
    def c2(self) -> float:
        return math.sqrt(self.g * self.h2)

    @property
    def u2(self) -> float:
        """Velocity of the uniform state, u2 = 2 (c0 - c2) (Riemann invariant); 2 c0 for a dry bed."""
        return 2.0 * (self.c0 - self.c2)

    @property
    def shock_speed(self) -> float:
        """Bore speed S = sqrt(g h2 (h2 + h1) / (2 h1)); for a dry bed, the front speed 2 c0."""
        if self.h1 == 0:
            return 2.0 * self.c0
        h1, h2 = self.h1, self.h2
        return math.sqrt(self.g * h2 * (h2 + h1) / (2.0 * h1))

    def front(self, t):
        """Front (bore or dry-bed tip) position x0 + S t."""
        return self.x0 + self.shock_speed * np.asarray(t, dtype=float)

    def rarefaction_head(self, t):
        """Upstream edge of the fan, x0 - c0 t."""
        return self.x0 - self.c0 * np.asarray(t, dtype=float)

    def rarefaction_tail(self, t):
        """Downstream edge of the fan, x0 + (u2 - c2) t (the front itself for a dry bed)."""
        return self.x0 + (self.u2 - self.c2) * np.asarray(t, dtype=float)

    def contact(self, t):
        """Where reservoir water meets tail water, x0 + u2 t."""
        return self.x0 + self.u2 * np.asarray(t, dtype=float)

    def state(self, x, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Depth h(x, t) and velocity u(x, t), vectorised in x; t > 0."""
        x = np.asarray(x, dtype=float)
        if t <= 0:
            h = np.where(x < self.x0, self.h0, self.h1)
            return h, np.zeros_like(x)
        xi = (x - self.x0) / t
        c0 = self.c0
        c_fan = (2.0 * c0 - xi) / 3.0
        u_fan = 2.0 * (xi + c0) / 3.0
        head, tail, bore = -c0, self.u2 - self.c2, self.shock_speed
        h = np.select([xi <= head, xi <= tail, xi <= bore], [self.h0, c_fan**2 / self.g, self.h2], self.h1)
        u = np.select([xi <= head, xi <= tail, xi <= bore], [0.0, u_fan, self.u2], 0.0)
        return h, u

    def depth(self, x, t: float) -> np.ndarray:
        return self.state(x, t)[0]

    def velocity(self, x, t: float) -> np.ndarray:
        return self.state(x, t)[1]


def intermediate_depth(h0: float, h1: float, g: float = G) -> float:
    """Solve 2 (sqrt(g h0) - sqrt(g h2)) = S(h2) (1 - h1/h2) for h1 < h2 < h0 (Stoker's state).

    Written in the unknown z = c2/c0 in (sqrt(r), 1), r = h1/h0, the equation is
    F(z) = 2 (1 - z) - sqrt(z^2 (z^2 + r) / (2 r)) (1 - r / z^2) = 0; F decreases from > 0 to < 0, so
    Brent's method on this bracket converges for any 0 < r < 1 (1e-12 to 1 - 1e-12 tested).
    """
    if not (h0 > 0 and 0 < h1 < h0):
        raise ValueError(f"need h0 > h1 > 0, got h0 = {h0}, h1 = {h1}")
    r = h1 / h0

    def residual(z: float) -> float:
        z2 = z * z
        return 2.0 * (1.0 - z) - math.sqrt(z2 * (z2 + r) / (2.0 * r)) * (1.0 - r / z2)

    lo, hi = math.sqrt(r), 1.0
    from scipy.optimize import brentq  # here: importing scipy.optimize takes 0.3 s
    z = brentq(residual, lo, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)
    return h0 * z * z
