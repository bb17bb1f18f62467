"""The task path (a circle) and the joint motion that follows it by resolved-rate IK with RK4."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from .arm import Arm
from .errors import ConfigError, TrajectoryError
from .kinematics import ee_bias_acceleration, ee_position_jacobian


def _finite_vector(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise ConfigError(f"{name}: expected shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: {arr.tolist()} is not finite; give finite numbers")
    return arr


def _positive(value: float, name: str, unit: str) -> None:
    if not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{name} must be a finite number > 0 {unit}, got {value}")


@dataclass(frozen=True)
class Circle:
    """A circular end-effector path, travelled counter-clockwise about ``normal``.

    Attributes:
        center: Centre [m].
        radius: Radius [m].
        normal: Normal of the circle's plane (any length); default vertical, a horizontal circle.
        period: Time per lap [s].
        laps: Number of laps (whole laps, so energies per lap are exact).
        rate: Sampling rate [Hz] (the paper: 500 Hz, 2 ms).
    """

    center: tuple[float, float, float] = (0.80, 0.0, 0.0)
    radius: float = 0.08
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    period: float = 4.0
    laps: int = 2
    rate: float = 500.0

    def __post_init__(self):
        _finite_vector(self.center, "center")
        n = _finite_vector(self.normal, "normal")
        if np.linalg.norm(n) == 0:
            raise ConfigError(
                "normal must not be the zero vector; e.g. 0 0 1 for a horizontal circle"
            )
        _positive(self.radius, "radius", "[m]")
        _positive(self.period, "period", "[s]")
        _positive(self.rate, "rate", "[Hz]")
        if isinstance(self.laps, bool) or int(self.laps) != self.laps or self.laps < 1:
            raise ConfigError(f"laps must be a whole number >= 1, got {self.laps}")
        if self.samples_per_lap < 4:
            raise ConfigError(
                f"rate {self.rate} Hz gives < 4 samples per {self.period} s lap; raise --rate"
            )

    @property
    def samples_per_lap(self) -> int:
        """Samples in one lap (period x rate, rounded)."""
        return round(self.period * self.rate)

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        """Orthonormal in-plane axes (e1, e2) with e1 x e2 along the normal; e1 is the world x
        axis projected on the plane (y if the normal is along x)."""
        n = np.asarray(self.normal, float) / np.linalg.norm(self.normal)
        a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = a - (a @ n) * n
        e1 /= np.linalg.norm(e1)
        return e1, np.cross(n, e1)

    def times(self) -> np.ndarray:
        """Sample times [s]: laps x samples_per_lap, the end point excluded (it is the start)."""
        return np.arange(self.laps * self.samples_per_lap) / self.rate

    def reference(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position [m], velocity [m/s] and acceleration [m/s^2] of the path at times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = 2 * math.pi / self.period
        e1, e2 = self.basis()
        c, s = np.cos(w * t)[:, None], np.sin(w * t)[:, None]
        r = self.radius
        x = np.asarray(self.center) + r * (c * e1 + s * e2)
        dx = r * w * (-s * e1 + c * e2)
        ddx = -(w**2) * r * (c * e1 + s * e2)
        return x, dx, ddx


@dataclass(frozen=True)
class JointTrajectory:
    """Joint motion along the path.

    Attributes:
        t: Sample times [s], shape (N,).
        q: Joint positions [rad], shape (N, nq).
        dq: Joint velocities [rad/s], shape (N, nv).
        ddq: Joint accelerations [rad/s^2], shape (N, nv), analytic (not finite differences).
        x_ref: Reference position [m], shape (N, 3).
        dx_ref: Reference velocity [m/s], shape (N, 3).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    x_ref: np.ndarray
    dx_ref: np.ndarray


def _rate(J: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Joint rates dq with J dq = b: exact solve for a square J, minimum norm otherwise."""
    if J.shape[0] == J.shape[1]:
        try:
            return np.linalg.solve(J, b)
        except np.linalg.LinAlgError:
            pass
    return np.linalg.lstsq(J, b, rcond=None)[0]


def initial_configuration(arm: Arm, x: np.ndarray, rows=(0, 1, 2), seed: int = 0) -> np.ndarray:
    """A configuration inside the joint limits that puts the end effector at ``x`` [m].

    Bounded least squares (scipy) from the middle of the joint ranges, then from seeded random
    starts. Raises TrajectoryError with the remaining distance if ``x`` cannot be reached.
    """
    model = arm.model
    lo, hi = arm.lower, arm.upper
    finite = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(finite, (lo + hi) / 2, 0.0)
    bounds = (np.where(finite, lo, -np.inf), np.where(finite, hi, np.inf))
    rng = np.random.default_rng(seed)
    target = np.asarray(x, float)[list(r for r in rows if r < 3)]
    pos_rows = [r for r in rows if r < 3]

    def residual(q):
        return ee_position_jacobian(arm, q, pos_rows)[0][pos_rows] - target

    def jac(q):
        return ee_position_jacobian(arm, q, pos_rows)[1]

    best = None
    for attempt in range(12):
        start = mid if attempt == 0 else np.where(finite, rng.uniform(lo, hi), rng.uniform(-1, 1))
        sol = least_squares(residual, start, jac=jac, bounds=bounds, xtol=1e-15, ftol=1e-15)
        if best is None or sol.cost < best.cost:
            best = sol
        if np.linalg.norm(sol.fun) < 1e-10:
            return sol.x
    del model
    raise TrajectoryError(
        f"the path point {np.round(x, 4).tolist()} m is {np.linalg.norm(best.fun):.4f} m outside "
        "the workspace reachable within the joint limits; move --center or reduce --radius"
    )


def track(
    arm: Arm, circle: Circle, gain: float = 20.0, rows=(0, 1, 2), q0: np.ndarray | None = None
) -> JointTrajectory:
    """Follow ``circle`` by resolved-rate IK, dq = J^-1 (dx_ref + k (x_ref - x)), with RK4.

    Accelerations are the exact time derivative of that rate law:
    ddq = J^-1 (ddx_ref + k (dx_ref - J dq) - dJ dq), with dJ dq from Pinocchio.

    Args:
        arm: The arm.
        circle: The path.
        gain: Feedback gain k [1/s] that pulls integration drift back onto the path.
        rows: Task rows (position rows by default).
        q0: Start configuration; default from :func:`initial_configuration`.

    Raises:
        TrajectoryError: If the path leaves the reachable workspace.
    """
    model = arm.model
    t = circle.times()
    h = 1.0 / circle.rate
    x_ref, dx_ref, ddx_ref = circle.reference(t)
    pos = [r for r in rows if r < 3]
    if len(pos) != len(rows):
        raise ConfigError("the circle task uses position axes only (x, y, z)")
    q = initial_configuration(arm, x_ref[0], rows) if q0 is None else np.asarray(q0, float)

    # The reference at every sample, the one after the last, and every half step, once.
    N = len(t)
    full = circle.reference(np.arange(N + 1) / circle.rate)[:2]
    half = circle.reference(t + h / 2)[:2]

    def f(ref, k, qk):
        x, J = ee_position_jacobian(arm, qk, pos)
        return _rate(J, ref[1][k][pos] + gain * (ref[0][k][pos] - x[pos]))

    Q = np.empty((N, model.nq))
    for k in range(N):
        Q[k] = q
        k1 = f(full, k, q)
        k2 = f(half, k, pin.integrate(model, q, k1 * h / 2))
        k3 = f(half, k, pin.integrate(model, q, k2 * h / 2))
        k4 = f(full, k + 1, pin.integrate(model, q, k3 * h))
        q = pin.integrate(model, q, (k1 + 2 * k2 + 2 * k3 + k4) * h / 6)
    dQ = np.empty((N, model.nv))
    ddQ = np.empty((N, model.nv))
    err = np.empty(N)
    for k in range(N):
        x, J = ee_position_jacobian(arm, Q[k], pos)
        err[k] = np.linalg.norm(x - x_ref[k])
        dQ[k] = _rate(J, dx_ref[k][pos] + gain * (x_ref[k][pos] - x[pos]))
        bias = ee_bias_acceleration(arm, Q[k], dQ[k], pos)
        ddQ[k] = _rate(J, ddx_ref[k][pos] + gain * (dx_ref[k][pos] - J @ dQ[k]) - bias)
    worst = int(np.argmax(err))
    if err[worst] > 1e-3:
        raise TrajectoryError(
            f"the arm cannot follow the circle: tracking error {err[worst]:.3g} m at "
            f"t = {t[worst]:.3f} s (the path leaves the reachable workspace or crosses a "
            "singularity); move --center or reduce --radius"
        )
    return JointTrajectory(t=t, q=Q, dq=dQ, ddq=ddQ, x_ref=x_ref, dx_ref=dx_ref)
