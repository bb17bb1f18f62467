"""The hydraulic circuit model (docs/physics.md, "Hydraulic circuit"): what powers the
actuators, and the one place each of its assumptions lives.

A drive model is a :class:`Drive`; the paper's is :class:`ConstantPressure` (a constant-pressure
pump and a symmetric 4-way valve with matched orifices per actuator). Built once per arm from
its ``[circuit]`` table (:func:`drive_of`), a drive gives, per sample and per
actuator:

- the chamber pressures pA, pB, the inlet flow Q, the mechanical, inlet-hydraulic and supply
  powers (:meth:`Drive.state`, a :class:`Hydraulics`);
- the pressure bounds and which samples respect them (:attr:`Drive.pressure_bounds`,
  :meth:`Drive.pressures_feasible`);
- the power pressure P_p and the linear and nonlinear power maps K_L and K (eqs. 12-19,
  :meth:`Drive.power_pressure`, :meth:`Drive.power_maps`);
- the supply power per unit end-effector speed over all directions of motion, unloaded
  (:meth:`Drive.unloaded_power_per_speed`, for the workspace map).

A new circuit (a load-sensing pump, displacement control, an electric drive) is one new
subclass here and one line in :func:`drive_model`.


"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hydromanip._chunks import chunks
from hydromanip.errors import ConfigError

if TYPE_CHECKING:
    from hydromanip.model.actuators import Circuit
    from hydromanip.model.arm import Arm

#: Relative slack on the pressure bounds, for round-off only [-] (of the supply pressure).
PRESSURE_RTOL = 1e-9

#: The power pressure variants of :meth:`Drive.power_pressure`.
POWER_PRESSURES = ("supply", "chamber")

#: Samples per chunk: the temporaries of one chunk stay in cache.
CHUNK = 16384


def motion_direction(v: np.ndarray) -> np.ndarray:
    """+1 for extension, -1 for retraction, per sample and actuator, shape of ``v`` (N, n).

    Where v = 0 the direction is undefined; the rule is: keep the last direction of motion;
    before the first motion, take the first direction of motion; an actuator that never moves
    counts as extending.
    """
    if len(v) and not (v == 0).any():  # every sample moves: the sign (the rule is moot)
        return np.where(v > 0, 1.0, -1.0)
    s = np.sign(v)
    moving = s != 0
    idx = np.where(moving, np.arange(len(v))[:, None], -1)
    last = np.maximum.accumulate(idx, axis=0)
    first = np.argmax(moving, axis=0)
    src = np.where(last >= 0, last, first[None, :])
    d = np.take_along_axis(s, src, axis=0)
    return np.where(d == 0, 1.0, d)


@dataclass(frozen=True)
class Hydraulics:
    """Hydraulic state at every sample, shape (N, n) each (the per-actuator constants (n,)).

    Attributes:
        direction: +1 extension, -1 retraction (see :func:`motion_direction`).
        pA: Cap-side pressure [Pa].
        pB: Rod-side pressure [Pa].
        Q: Inlet flow [m^3/s], >= 0 (A_A v into the cap side, A_B |v| into the rod side).
        P_mech: Mechanical power F v [W].
        P_hyd: Hydraulic power at the inlet p_in Q [W].
        P_pump: Power the supply delivers [W] (p_s Q for a constant-pressure supply).
        pressure_ok: The pressures are within the drive's bounds (else saturation or
            cavitation); see :meth:`Drive.pressures_feasible`.
        cap_area, annulus_area: A_A and A_B of each actuator [m^2], shape (n,).
        bernoulli_cap, bernoulli_rod: K_b of each actuator's cap and rod side [Pa s^2/m^2]
            (eqs. 8-11), shape (n,).

    The inlet quantities, selections by the direction, are computed when asked for:
    ``A_in``, ``p_in`` and ``K_b``.
    """

    direction: np.ndarray
    pA: np.ndarray
    pB: np.ndarray
    Q: np.ndarray
    P_mech: np.ndarray
    P_hyd: np.ndarray
    P_pump: np.ndarray
    pressure_ok: np.ndarray
    cap_area: np.ndarray
    annulus_area: np.ndarray
    bernoulli_cap: np.ndarray
    bernoulli_rod: np.ndarray

    @property
    def A_in(self) -> np.ndarray:
        """Inlet area for the current direction [m^2]."""
        return np.where(self.direction > 0, self.cap_area, self.annulus_area)

    @property
    def p_in(self) -> np.ndarray:
        """Inlet chamber pressure [Pa]."""
        return np.where(self.direction > 0, self.pA, self.pB)

    @property
    def K_b(self) -> np.ndarray:
        """Bernoulli coefficient of the inlet side [Pa s^2/m^2] (eqs. 8-11)."""
        return np.where(self.direction > 0, self.bernoulli_cap, self.bernoulli_rod)

    @property
    def valve_loss(self) -> np.ndarray:
        """Supply minus mechanical power [W]; >= 0 wherever the pressures are feasible."""
        return self.P_pump - self.P_mech


def bernoulli_ratio(hyd: Hydraulics, P_p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """K_b v^2 / P_p [-], (N, n): how far the nonlinear power map is from the linear one."""
    return hyd.K_b * v**2 / P_p


class Drive(ABC):
    """What powers the actuators of an arm: the interface every drive model implements.

    The methods take the arm for its actuators (areas ``cap_area``, ``annulus_area``
    [m^2], ``is_cylinder``); forces ``F`` [N], rod velocities ``v`` [m/s] and the results are
    (N, n) arrays, one column per actuator.
    """

    @property
    @abstractmethod
    def pressure_bounds(self) -> tuple[float, float]:
        """(lowest, highest) chamber pressure the circuit can hold [Pa]; their difference is
        the largest pressure difference across an actuator."""

    @abstractmethod
    def state(self, arm: Arm, F: np.ndarray, v: np.ndarray) -> Hydraulics:
        """Pressures, flows and powers of every actuator delivering ``F`` at ``v``."""

    @abstractmethod
    def pressures_feasible(self, pA: np.ndarray, pB: np.ndarray) -> np.ndarray:
        """True where both chamber pressures [Pa] are within :attr:`pressure_bounds` (up to
        round-off), same shape."""

    @abstractmethod
    def power_pressure(self, hyd: Hydraulics, variant: str = "supply") -> np.ndarray:
        """P_p of eqs. 12-19 [Pa], (N, n), for a variant of :data:`POWER_PRESSURES`."""

    @abstractmethod
    def power_maps(
        self, D: np.ndarray, hyd: Hydraulics, P_p: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The linear and nonlinear power maps K_L and K [W s/rad], (N, n, nv), of the moment
        arms ``D`` = dL/dq (N, n, nv)."""

    @abstractmethod
    def unloaded_power_per_speed(self, arm: Arm, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Supply power per unit end-effector speed [W s/m] with no load, (mean over the
        directions of motion, worst direction), each (N,), for ``G`` (N, n, m) = the rod speed
        per unit task-space velocity (D J^-1 for a square J)."""


@dataclass(frozen=True)
class ConstantPressure(Drive):
    """The paper's circuit (docs/physics.md, "Valve law"): a pump holding the supply
    pressure p_s, a tank at p_t, and per actuator a symmetric 4-way valve with matched
    orifices (the same opening and discharge coefficient on the supply and the return path).

    Attributes:
        supply_pressure: p_s [Pa].
        tank_pressure: p_t [Pa], below p_s.
        density: Oil density rho [kg/m^3].
        port_area: Cross-section of each cylinder port [m^2].
    """

    supply_pressure: float
    tank_pressure: float
    density: float
    port_area: float

    @classmethod
    def from_circuit(cls, circuit: Circuit) -> ConstantPressure:
        """The drive of the actuators TOML's ``[circuit]`` table."""
        return cls(
            circuit.supply_pressure, circuit.tank_pressure, circuit.density, circuit.port_area
        )

    @property
    def pressure_bounds(self) -> tuple[float, float]:
        """(p_t, p_s) [Pa]."""
        return self.tank_pressure, self.supply_pressure

    def bernoulli(self, arm: Arm) -> tuple[np.ndarray, np.ndarray]:
        """K_b for flow into the cap side and into the rod side [Pa s^2/m^2] (eqs. 8-11), (n,)
        each: K_b = rho (A_pist^2 - A_port^2) / (2 A_port^2), zero for rotary actuators (no
        piston)."""
        rho, port = self.density, self.port_area
        kb = [rho * (a**2 - port**2) / (2 * port**2) for a in (arm.cap_area, arm.annulus_area)]
        return tuple(np.where(arm.is_cylinder, k, 0.0) for k in kb)

    def chamber_pressures(
        self, F: np.ndarray, direction: np.ndarray, cap_area, annulus_area
    ) -> tuple[np.ndarray, np.ndarray]:
        """Chamber pressures pA (cap side), pB (rod side) [Pa] that deliver the force ``F``
        [N] in the ``direction`` of motion (+1 extension, -1 retraction); areas [m^2] broadcast
        against ``F``.

        The valve law: the supply feeds the inlet chamber (cap side when extending), the
        outlet chamber drains to the tank, and matched orifices pass the same flow at
        (p_s - p_in) / (p_out - p_t) = (A_in / A_out)^2. With the force balance
        F = pA A_A - pB A_B, that is, s F = p_in A_in - p_out A_out for the direction s:

            p_out = (A_in (p_s + c p_t) - s F) / (c A_in + A_out),  c = (A_in / A_out)^2
            p_in = p_s - c (p_out - p_t)

        The force balance holds for the computed c whatever its rounding.
        """
        p_s, p_t = self.supply_pressure, self.tank_pressure
        ext = np.asarray(direction) > 0
        A_in = np.where(ext, cap_area, annulus_area)
        A_out = np.where(ext, annulus_area, cap_area)
        c = (A_in / A_out) ** 2
        p_out = (A_in * (p_s + c * p_t) - np.where(ext, F, -F)) / (c * A_in + A_out)
        p_in = p_s - c * (p_out - p_t)
        return np.where(ext, p_in, p_out), np.where(ext, p_out, p_in)

    def pressures_feasible(self, pA: np.ndarray, pB: np.ndarray) -> np.ndarray:
        """p_t <= pA, pB <= p_s, each bound widened by PRESSURE_RTOL p_s for round-off."""
        slack = PRESSURE_RTOL * self.supply_pressure
        lo, hi = self.tank_pressure - slack, self.supply_pressure + slack
        return (np.minimum(pA, pB) >= lo) & (np.maximum(pA, pB) <= hi)

    def state(self, arm: Arm, F: np.ndarray, v: np.ndarray) -> Hydraulics:
        """Pressures by :meth:`chamber_pressures`; inlet flow Q = A_in |v|; powers
        P_mech = F v, P_hyd = p_in Q and P_pump = p_s Q (the pump delivers the inlet flow at
        the supply pressure). Evaluated chunk by chunk of samples."""
        F, v = np.asarray(F, float), np.asarray(v, float)
        direction = motion_direction(v)
        A_A, A_B = np.asarray(arm.cap_area, float), np.asarray(arm.annulus_area, float)
        out = {k: np.empty(F.shape) for k in ("pA", "pB", "Q", "P_mech", "P_hyd", "P_pump")}
        ok = np.empty(F.shape, dtype=bool)
        for sl in chunks(len(F), CHUNK):
            ext = direction[sl] > 0
            pA, pB = self.chamber_pressures(F[sl], direction[sl], A_A, A_B)
            Q = np.where(ext, A_A, A_B) * np.abs(v[sl])
            out["pA"][sl], out["pB"][sl], out["Q"][sl] = pA, pB, Q
            out["P_mech"][sl] = F[sl] * v[sl]
            out["P_hyd"][sl] = np.where(ext, pA, pB) * Q
            out["P_pump"][sl] = self.supply_pressure * Q
            ok[sl] = self.pressures_feasible(pA, pB)
        kb_cap, kb_rod = self.bernoulli(arm)
        return Hydraulics(
            direction=direction,
            pressure_ok=ok,
            cap_area=A_A,
            annulus_area=A_B,
            bernoulli_cap=kb_cap,
            bernoulli_rod=kb_rod,
            **out,
        )

    def power_pressure(self, hyd: Hydraulics, variant: str = "supply") -> np.ndarray:
        """P_p [Pa], (N, n): the supply pressure ("supply", the default; then K_L dq is the
        signed pump power per actuator) or the computed inlet chamber pressure ("chamber").

        Raises:
            ConfigError: ``variant`` is not one of :data:`POWER_PRESSURES`.
        """
        if variant == "supply":  # a read-only broadcast of the constant: no memory per sample
            return np.broadcast_to(np.float64(self.supply_pressure), hyd.pA.shape)
        if variant == "chamber":
            return hyd.p_in
        raise ConfigError(f"power pressure {variant!r} is not one of: {', '.join(POWER_PRESSURES)}")

    def power_maps(
        self, D: np.ndarray, hyd: Hydraulics, P_p: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """K_L = diag(P_p A_in) D and K = diag(A_in (P_p + K_b v^2)) D (eqs. 16-19, with the
        piston area kept); for the paper's arm D = diag(dL_i/dq_i).

        The unloaded map of a batch of configurations (the workspace map's): ``hyd`` =
        ``state(arm, 0, 0)`` (never moving: extending), ``P_p`` from "supply" and ``v`` = 0.
        """
        A_in = hyd.A_in
        K_L = (P_p * A_in)[:, :, None] * D
        K = (A_in * (P_p + hyd.K_b * v**2))[:, :, None] * D
        return K_L, K

    def unloaded_power_per_speed(self, arm: Arm, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pump power p_s sum_i A_in,i |v_i| per unit end-effector speed, v = G e for a unit
        direction e in R^m [W s/m], (mean over a uniform e, max over e), each (N,).

        Mean: each |v_i| = |g_i . e| has mean |g_i| E|e_1| over the sphere, and e and -e
        (extension, retraction) are equally likely, so A_in,i averages to (A_A + A_B) / 2;
        E|e_1| = Gamma(m/2) / (sqrt(pi) Gamma((m+1)/2)) (1/2 in 3-D). Worst: with c_i = A_A
        where v_i > 0 and -A_B elsewhere the power is p_s (sum_i c_i g_i) . e, so its maximum
        is p_s max over the 2^n sign choices of |sum_i c_i g_i|.
        """
        G = np.asarray(G, float)
        m = G.shape[2]
        A_A, A_B = np.asarray(arm.cap_area, float), np.asarray(arm.annulus_area, float)
        e_abs = math.gamma(m / 2) / (math.sqrt(math.pi) * math.gamma((m + 1) / 2))
        norms = np.sqrt(np.einsum("Nim,Nim->Ni", G, G))
        mean = self.supply_pressure * e_abs * norms @ ((A_A + A_B) / 2)
        # row k: c_i = A_A,i where bit i of k is set (extension), -A_B,i elsewhere
        bits = (np.arange(2 ** len(A_A))[:, None] >> np.arange(len(A_A))) & 1
        choices = np.where(bits == 1, A_A, -A_B)
        W = choices @ G  # (N, 2^n, m)
        worst = self.supply_pressure * np.sqrt(np.einsum("Ncm,Ncm->Nc", W, W).max(axis=1))
        return mean, worst


def drive_model(circuit: Circuit) -> Drive:
    """The drive model of an actuators TOML's ``[circuit]`` table (the paper's circuit:
    :class:`ConstantPressure`)."""
    return ConstantPressure.from_circuit(circuit)


def drive_of(arm: Arm) -> Drive:
    """The drive model of ``arm`` (of its ``[circuit]`` table)."""
    return drive_model(arm.circuit)
