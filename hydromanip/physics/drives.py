"""The drive models (docs/physics.md, "Hydraulic circuit" and "Drives"): what powers the
actuators, and the one place each of their assumptions lives.

A drive model is a :class:`Drive`; the paper's is :class:`ConstantPressure` (a constant-pressure
pump and a symmetric 4-way valve with matched orifices per actuator); the others are
:class:`LoadSensing`, :class:`DisplacementControl` and :class:`Electric`, selected by the
``[circuit]`` table's ``kind`` (:data:`DRIVE_KINDS`; :func:`with_drive` puts another drive on
an arm). Built once per arm from its ``[circuit]`` table (:func:`drive_of`), a drive gives, per
sample and per actuator:

- the chamber pressures pA, pB, the inlet flow Q, the mechanical, inlet-hydraulic and supply
  powers, the pump pressure and the losses by kind (:meth:`Drive.state`, a
  :class:`Hydraulics`);
- the pressure bounds and which samples respect them (:attr:`Drive.pressure_bounds`,
  :meth:`Drive.pressures_feasible`);
- the power pressure P_p and the linear and nonlinear power maps K_L and K (eqs. 12-19,
  :meth:`Drive.power_pressure`, :meth:`Drive.power_maps`);
- the supply power per unit end-effector speed over all directions of motion, unloaded
  (:meth:`Drive.unloaded_power_per_speed`, for the workspace map).

A new drive is one new subclass here, one name in
:data:`hydromanip.model.actuators.CIRCUIT_KINDS` and one entry in ``_DRIVES``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

import numpy as np

from hydromanip._chunks import chunks
from hydromanip.errors import ConfigError
from hydromanip.model.actuators import CIRCUIT_KINDS, Circuit, Motor, circuit_with

if TYPE_CHECKING:
    from hydromanip.model.arm import Arm

#: The drive models by name (the ``[circuit]`` kinds), in the order of docs/physics.md.
DRIVE_KINDS = CIRCUIT_KINDS

#: Where the power that the source delivers and the arm does not take goes (docs/physics.md,
#: "Drives"): across the metering valves, in the pumps, in the gearboxes, in the motor windings,
#: and braking power the source cannot take back (dissipated in a brake resistor or relief
#: valve).
LOSS_KINDS = ("throttling", "pump", "gear", "copper", "braking")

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
    """The state of a drive at every sample, shape (N, n) each (the per-actuator constants (n,)).

    Named for the paper's circuit; every drive returns one. An electric drive has no chambers:
    its pA, pB, Q, P_hyd and P_pump are NaN and its areas 1 (its actuator rate is the joint
    rate).

    Attributes:
        direction: +1 extension, -1 retraction (see :func:`motion_direction`).
        pA: Cap-side pressure [Pa].
        pB: Rod-side pressure [Pa].
        Q: Inlet flow [m^3/s], >= 0 (A_A v into the cap side, A_B |v| into the rod side).
        P_mech: Mechanical power F v (tau dq for the electric drive's joint motors) [W].
        P_hyd: Hydraulic power at the inlet p_in Q [W].
        P_pump: Power the pump delivers [W] (p_s Q for a constant-pressure supply); P_supply for
            every hydraulic drive, NaN for the electric one.
        pressure_ok: The pressures are within the drive's bounds (else saturation or
            cavitation); see :meth:`Drive.pressures_feasible`.
        cap_area, annulus_area: A_A and A_B of each actuator [m^2], shape (n,).
        bernoulli_cap, bernoulli_rod: K_b of each actuator's cap and rod side [Pa s^2/m^2]
            (eqs. 8-11), shape (n,); zero for the drives without metering valves.
        P_supply: Power drawn from the source [W]: pump shaft or electrical power, (P56).
        p_supply: The pump pressure [Pa], (N,), or None where there is no single one
            (displacement control: a pump per actuator; electric).
        losses: By each of :data:`LOSS_KINDS`, [W], (N, n); >= 0 wherever the pressures are
            feasible, and they add up to P_supply - P_mech (P57).
        power_gain: dP_supply/dr at the sample's loads, r the actuator rate (rod speed, or the
            joint rate for the electric drive) [W s/m or W s/rad]: the diagonal of the linear
            power map (P62).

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
    P_supply: np.ndarray
    p_supply: np.ndarray | None
    losses: dict[str, np.ndarray]
    power_gain: np.ndarray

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
        """Power throttled across the valves [W] (supply minus mechanical power for the
        valve-controlled drives); >= 0 wherever the pressures are feasible."""
        return self.losses["throttling"]


def bernoulli_ratio(hyd: Hydraulics, P_p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """K_b v^2 / P_p [-], (N, n): how far the nonlinear power map is from the linear one (0
    where K_b v^2 = 0, as for the drives without a Bernoulli term)."""
    num = hyd.K_b * v**2
    return np.divide(num, P_p, out=np.zeros(num.shape), where=num != 0)


def _losses(shape: tuple, **given: np.ndarray) -> dict[str, np.ndarray]:
    """The losses of every kind of :data:`LOSS_KINDS`: those ``given``, read-only zeros else."""
    zero = np.broadcast_to(np.float64(0.0), shape)
    return {kind: given.get(kind, zero) for kind in LOSS_KINDS}


def valve_pressures(F, direction, cap_area, annulus_area, p_s, p_t) -> tuple:
    """Chamber pressures pA (cap side), pB (rod side) [Pa] that deliver the force ``F``
    [N] in the ``direction`` of motion (+1 extension, -1 retraction) behind a matched-orifice
    valve fed at ``p_s`` [Pa] (scalar or broadcast against ``F``); areas [m^2] broadcast too.

    The valve law: the supply feeds the inlet chamber (cap side when extending), the
    outlet chamber drains to the tank, and matched orifices pass the same flow at
    (p_s - p_in) / (p_out - p_t) = (A_in / A_out)^2. With the force balance
    F = pA A_A - pB A_B, that is, s F = p_in A_in - p_out A_out for the direction s:

        p_out = (A_in (p_s + c p_t) - s F) / (c A_in + A_out),  c = (A_in / A_out)^2
        p_in = p_s - c (p_out - p_t)

    The force balance holds for the computed c whatever its rounding.
    """
    ext = np.asarray(direction) > 0
    A_in = np.where(ext, cap_area, annulus_area)
    A_out = np.where(ext, annulus_area, cap_area)
    c = (A_in / A_out) ** 2
    p_out = (A_in * (p_s + c * p_t) - np.where(ext, F, -F)) / (c * A_in + A_out)
    p_in = p_s - c * (p_out - p_t)
    return np.where(ext, p_in, p_out), np.where(ext, p_out, p_in)


class Drive(ABC):
    """What powers the actuators of an arm: the interface every drive model implements.

    The methods take the arm for its actuators (areas ``cap_area``, ``annulus_area``
    [m^2], ``is_cylinder``); forces ``F`` [N], rod velocities ``v`` [m/s] and the results are
    (N, n) arrays, one column per actuator.
    """

    @classmethod
    def from_circuit(cls, circuit: Circuit) -> Drive:
        """The drive of the actuators TOML's ``[circuit]`` table: each field of the drive is
        the table's value of the same name."""
        return cls(**{f.name: getattr(circuit, f.name) for f in fields(cls)})

    @property
    @abstractmethod
    def pressure_bounds(self) -> tuple[float, float]:
        """(lowest, highest) chamber pressure the circuit can hold [Pa]; their difference is
        the largest pressure difference across an actuator."""

    @abstractmethod
    def state(
        self,
        arm: Arm,
        F: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray | None = None,
        dq: np.ndarray | None = None,
    ) -> Hydraulics:
        """Pressures, flows, powers and losses of every actuator delivering ``F`` at ``v``;
        ``tau`` [N m] and ``dq`` [rad/s] (N, n), the torque and rate of each actuator's joint,
        are needed by the drives with joint motors."""

    @abstractmethod
    def pressures_feasible(self, pA: np.ndarray, pB: np.ndarray) -> np.ndarray:
        """True where both chamber pressures [Pa] are within :attr:`pressure_bounds` (up to
        round-off), same shape."""

    def power_pressure(self, hyd: Hydraulics, variant: str = "supply") -> np.ndarray:
        """P_p of eqs. 12-19 [Pa], (N, n), for a variant of :data:`POWER_PRESSURES`: the
        source power per unit inlet flow at the sample's loads, ``power_gain / A_in``
        ("supply", (P62)), or the computed inlet chamber pressure ("chamber").

        Raises:
            ConfigError: ``variant`` is not one of :data:`POWER_PRESSURES`.
        """
        if variant == "supply":
            return self._supply_power_pressure(hyd)
        if variant == "chamber":
            return hyd.p_in
        raise ConfigError(f"power pressure {variant!r} is not one of: {', '.join(POWER_PRESSURES)}")

    def _supply_power_pressure(self, hyd: Hydraulics) -> np.ndarray:
        return hyd.power_gain / hyd.A_in

    def rate_map(self, arm: Arm, D: np.ndarray) -> np.ndarray:
        """The map from joint rates to the actuator rates the drive sees, (N, n, nv): the
        moment arms ``D`` = dL/dq for the hydraulic drives."""
        return D

    def power_maps(
        self, D: np.ndarray, hyd: Hydraulics, P_p: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """K_L = diag(P_p A_in) D and K = diag(A_in (P_p + K_b v^2)) D [W s/rad], (N, n, nv)
        (eqs. 16-19, with the piston area kept); for the paper's arm D = diag(dL_i/dq_i).
        ``D`` is :meth:`rate_map` of the moment arms.

        The unloaded map of a batch of configurations (the workspace map's): ``hyd`` =
        ``state(arm, 0, 0)`` (never moving: extending), ``P_p`` from "supply" and ``v`` = 0.
        """
        A_in = hyd.A_in
        K_L = (P_p * A_in)[:, :, None] * D
        K = (A_in * (P_p + hyd.K_b * v**2))[:, :, None] * D
        return K_L, K

    @abstractmethod
    def unloaded_power_per_speed(self, arm: Arm, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Supply power per unit end-effector speed [W s/m] with no load, (mean over the
        directions of motion, worst direction), each (N,), for ``G`` (N, n, m) = the rod speed
        per unit task-space velocity (D J^-1 for a square J)."""


def _valve_power_per_speed(arm: Arm, G: np.ndarray, p: float) -> tuple[np.ndarray, np.ndarray]:
    """Pump power p sum_i A_in,i |v_i| per unit end-effector speed, v = G e for a unit
    direction e in R^m [W s/m], (mean over a uniform e, max over e), each (N,).

    Mean: each |v_i| = |g_i . e| has mean |g_i| E|e_1| over the sphere, and e and -e
    (extension, retraction) are equally likely, so A_in,i averages to (A_A + A_B) / 2;
    E|e_1| = Gamma(m/2) / (sqrt(pi) Gamma((m+1)/2)) (1/2 in 3-D). Worst: with c_i = A_A
    where v_i > 0 and -A_B elsewhere the power is p (sum_i c_i g_i) . e, so its maximum
    is p max over the 2^n sign choices of |sum_i c_i g_i|.
    """
    G = np.asarray(G, float)
    m = G.shape[2]
    A_A, A_B = np.asarray(arm.cap_area, float), np.asarray(arm.annulus_area, float)
    e_abs = math.gamma(m / 2) / (math.sqrt(math.pi) * math.gamma((m + 1) / 2))
    norms = np.sqrt(np.einsum("Nim,Nim->Ni", G, G))
    mean = p * e_abs * norms @ ((A_A + A_B) / 2)
    # row k: c_i = A_A,i where bit i of k is set (extension), -A_B,i elsewhere
    bits = (np.arange(2 ** len(A_A))[:, None] >> np.arange(len(A_A))) & 1
    choices = np.where(bits == 1, A_A, -A_B)
    W = choices @ G  # (N, 2^n, m)
    worst = p * np.sqrt(np.einsum("Ncm,Ncm->Nc", W, W).max(axis=1))
    return mean, worst


@dataclass(frozen=True)
class _HydraulicDrive(Drive):
    """What the hydraulic drives share: a tank at p_t, a relief (or supply) pressure p_s, the
    oil and the cylinder ports.

    Attributes:
        supply_pressure: p_s [Pa]: the constant supply, or the relief setting.
        tank_pressure: p_t [Pa], below p_s (the charge pressure of displacement control).
        density: Oil density rho [kg/m^3].
        port_area: Cross-section of each cylinder port [m^2].
    """

    supply_pressure: float
    tank_pressure: float
    density: float
    port_area: float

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

    def pressures_feasible(self, pA: np.ndarray, pB: np.ndarray) -> np.ndarray:
        """p_t <= pA, pB <= p_s, each bound widened by PRESSURE_RTOL p_s for round-off."""
        slack = PRESSURE_RTOL * self.supply_pressure
        lo, hi = self.tank_pressure - slack, self.supply_pressure + slack
        return (np.minimum(pA, pB) >= lo) & (np.maximum(pA, pB) <= hi)

    def _inlet(self, arm: Arm, v: np.ndarray):
        """direction, ext mask, A_A, A_B (n,), A_in, A_out (N, n) of rod velocities ``v``."""
        direction = motion_direction(v)
        ext = direction > 0
        A_A, A_B = np.asarray(arm.cap_area, float), np.asarray(arm.annulus_area, float)
        return direction, ext, A_A, A_B, np.where(ext, A_A, A_B), np.where(ext, A_B, A_A)


@dataclass(frozen=True)
class ConstantPressure(_HydraulicDrive):
    """The paper's circuit (docs/physics.md, "Valve law"): a pump holding the supply
    pressure p_s, a tank at p_t, and per actuator a symmetric 4-way valve with matched
    orifices (the same opening and discharge coefficient on the supply and the return path).
    """

    def chamber_pressures(
        self, F: np.ndarray, direction: np.ndarray, cap_area, annulus_area
    ) -> tuple[np.ndarray, np.ndarray]:
        """Chamber pressures pA, pB [Pa] at the supply pressure: :func:`valve_pressures`."""
        return valve_pressures(
            F, direction, cap_area, annulus_area, self.supply_pressure, self.tank_pressure
        )

    def state(self, arm: Arm, F: np.ndarray, v: np.ndarray, tau=None, dq=None) -> Hydraulics:
        """Pressures by :meth:`chamber_pressures`; inlet flow Q = A_in |v|; powers
        P_mech = F v, P_hyd = p_in Q and P_pump = P_supply = p_s Q (the pump delivers the inlet
        flow at the supply pressure); all of P_pump - P_mech is throttled. Evaluated chunk by
        chunk of samples."""
        F, v = np.asarray(F, float), np.asarray(v, float)
        direction = motion_direction(v)
        A_A, A_B = np.asarray(arm.cap_area, float), np.asarray(arm.annulus_area, float)
        names = ("pA", "pB", "Q", "P_mech", "P_hyd", "P_pump", "throttling")
        out = {k: np.empty(F.shape) for k in names}
        ok = np.empty(F.shape, dtype=bool)
        for sl in chunks(len(F), CHUNK):
            ext = direction[sl] > 0
            pA, pB = self.chamber_pressures(F[sl], direction[sl], A_A, A_B)
            Q = np.where(ext, A_A, A_B) * np.abs(v[sl])
            out["pA"][sl], out["pB"][sl], out["Q"][sl] = pA, pB, Q
            out["P_mech"][sl] = F[sl] * v[sl]
            out["P_hyd"][sl] = np.where(ext, pA, pB) * Q
            out["P_pump"][sl] = self.supply_pressure * Q
            out["throttling"][sl] = out["P_pump"][sl] - out["P_mech"][sl]
            ok[sl] = self.pressures_feasible(pA, pB)
        kb_cap, kb_rod = self.bernoulli(arm)
        throttling = out.pop("throttling")
        return Hydraulics(
            direction=direction,
            pressure_ok=ok,
            cap_area=A_A,
            annulus_area=A_B,
            bernoulli_cap=kb_cap,
            bernoulli_rod=kb_rod,
            P_supply=out["P_pump"],
            p_supply=np.full(len(F), self.supply_pressure),
            losses=_losses(F.shape, throttling=throttling),
            power_gain=self.supply_pressure * np.where(direction > 0, A_A, A_B),
            **out,
        )

    def _supply_power_pressure(self, hyd: Hydraulics) -> np.ndarray:
        """The supply pressure: then K_L dq is the signed pump power per actuator (a read-only
        broadcast of the constant: no memory per sample)."""
        return np.broadcast_to(np.float64(self.supply_pressure), hyd.pA.shape)

    def unloaded_power_per_speed(self, arm: Arm, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`_valve_power_per_speed` at the supply pressure."""
        return _valve_power_per_speed(arm, G, self.supply_pressure)


@dataclass(frozen=True)
class LoadSensing(_HydraulicDrive):
    """A load-sensing pump (docs/physics.md, "Drives", (P58)): it delivers the highest inlet
    pressure an actuator needs plus a margin, between a standby pressure and the relief setting
    p_s; each actuator's matched-orifice valve throttles the rest.

    Attributes:
        margin: Pressure above the highest need [Pa], >= 0.
        standby_pressure: Lowest pump pressure [Pa].
    """

    margin: float
    standby_pressure: float

    def required_pressures(self, F, ext, A_in, A_out) -> np.ndarray:
        """p_req = (s F + A_out p_t) / A_in [Pa], (N, n): the inlet pressure that delivers F
        with the outlet at tank pressure and no throttling."""
        return (np.where(ext, F, -F) + A_out * self.tank_pressure) / A_in

    def pump_pressure(self, p_req: np.ndarray) -> np.ndarray:
        """p_LS = clip(max_i p_req,i + margin, standby, p_s) [Pa], (N,) (P58)."""
        need = p_req.max(axis=1) + self.margin
        return np.clip(need, self.standby_pressure, self.supply_pressure)

    def state(self, arm: Arm, F: np.ndarray, v: np.ndarray, tau=None, dq=None) -> Hydraulics:
        """The valve law (:func:`valve_pressures`) at p_LS; Q = A_in |v|; P_supply = P_pump =
        p_LS Q; all of P_supply - P_mech is throttled. A sample where an actuator needs more
        than the relief setting (p_req + margin > p_s) is infeasible."""
        F, v = np.asarray(F, float), np.asarray(v, float)
        direction, ext, A_A, A_B, A_in, A_out = self._inlet(arm, v)
        p_req = self.required_pressures(F, ext, A_in, A_out)
        p_ls = self.pump_pressure(p_req)
        pA, pB = valve_pressures(F, direction, A_A, A_B, p_ls[:, None], self.tank_pressure)
        Q = A_in * np.abs(v)
        P_mech, P_supply = F * v, p_ls[:, None] * Q
        slack = PRESSURE_RTOL * self.supply_pressure
        ok = self.pressures_feasible(pA, pB) & (p_req + self.margin <= self.supply_pressure + slack)
        kb_cap, kb_rod = self.bernoulli(arm)
        return Hydraulics(
            direction=direction,
            pA=pA,
            pB=pB,
            Q=Q,
            P_mech=P_mech,
            P_hyd=np.where(ext, pA, pB) * Q,
            P_pump=P_supply,
            pressure_ok=ok,
            cap_area=A_A,
            annulus_area=A_B,
            bernoulli_cap=kb_cap,
            bernoulli_rod=kb_rod,
            P_supply=P_supply,
            p_supply=p_ls,
            losses=_losses(F.shape, throttling=P_supply - P_mech),
            power_gain=p_ls[:, None] * A_in,
        )

    def _supply_power_pressure(self, hyd: Hydraulics) -> np.ndarray:
        """p_LS of each sample for every actuator."""
        return np.broadcast_to(hyd.p_supply[:, None], hyd.pA.shape)

    def unloaded_power_per_speed(self, arm: Arm, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`_valve_power_per_speed` at p_LS of zero forces, the larger need of the two
        directions (p_req = p_t A_out / A_in): exact for p_t = 0, an upper bound else."""
        A_A, A_B = np.asarray(arm.cap_area, float), np.asarray(arm.annulus_area, float)
        need = self.tank_pressure * np.maximum(A_B / A_A, A_A / A_B).max()
        p = float(np.clip(need + self.margin, self.standby_pressure, self.supply_pressure))
        return _valve_power_per_speed(arm, G, p)


def _source_power(P_raw: np.ndarray, feeds_back: bool):
    """(P_supply, braking) [W] of a source that takes negative power back only if
    ``feeds_back``: P_supply = P_raw, or max(P_raw, 0) with the rest dissipated in braking."""
    P_supply = P_raw if feeds_back else np.maximum(P_raw, 0.0)
    return P_supply, P_supply - P_raw


def _mode_factor(P_mech: np.ndarray, eta) -> np.ndarray:
    """1 / eta where the actuator drives the load (P_mech >= 0), eta where the load drives it:
    the power the source side sees per unit mechanical power."""
    return np.where(P_mech >= 0, 1.0 / eta, eta)


@dataclass(frozen=True)
class DisplacementControl(_HydraulicDrive):
    """A variable pump per cylinder in a closed circuit (docs/physics.md, "Drives", (P59)):
    no valve; the pump delivers F v, its shaft power is F v / eta driving and F v eta braking
    (taken back only with recuperation). The charge circuit that makes up the area difference
    holds the low-pressure side at p_t; its losses are neglected.

    Attributes:
        pump_efficiency: eta in (0, 1].
        recuperation: The pumps take braking power back to the prime mover.
    """

    pump_efficiency: float
    recuperation: bool

    def state(self, arm: Arm, F: np.ndarray, v: np.ndarray, tau=None, dq=None) -> Hydraulics:
        """Low side at p_t, high side from the force balance (pA = (F + A_B p_t) / A_A for
        F >= 0, pB = (A_A p_t - F) / A_B else); Q = A_in |v|; P_supply = P_pump by (P59);
        pump loss P_shaft - F v, braking loss what the pump cannot take back. Infeasible where
        the high side exceeds the relief setting p_s."""
        F, v = np.asarray(F, float), np.asarray(v, float)
        direction, ext, A_A, A_B, A_in, _ = self._inlet(arm, v)
        p_t, pos = self.tank_pressure, F >= 0
        pA = np.where(pos, (F + A_B * p_t) / A_A, p_t)
        pB = np.where(pos, p_t, (A_A * p_t - F) / A_B)
        Q = A_in * np.abs(v)
        P_mech = F * v
        factor = _mode_factor(P_mech, self.pump_efficiency)
        P_shaft = P_mech * factor
        P_supply, braking = _source_power(P_shaft, self.recuperation)
        gain = F * np.where(P_shaft == P_supply, factor, 0.0)
        zero = np.zeros(arm.n)
        return Hydraulics(
            direction=direction,
            pA=pA,
            pB=pB,
            Q=Q,
            P_mech=P_mech,
            P_hyd=np.where(ext, pA, pB) * Q,
            P_pump=P_supply,
            pressure_ok=self.pressures_feasible(pA, pB),
            cap_area=A_A,
            annulus_area=A_B,
            bernoulli_cap=zero,
            bernoulli_rod=zero,
            P_supply=P_supply,
            p_supply=None,
            losses=_losses(F.shape, pump=P_shaft - P_mech, braking=braking),
            power_gain=gain,
        )

    def unloaded_power_per_speed(self, arm: Arm, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Zero: with no load the pumps deliver no power (F = 0 in (P59))."""
        zero = np.zeros(len(G))
        return zero, zero


#: The nominal electric drive of a joint the TOML gives no motor (docs/physics.md, "Drives"):
#: rated motor speed [rad/s] (3000 rpm) reached at the URDF velocity limit, the back-EMF at it
#: [V] (k_t = U / w_m), the gearbox efficiency [-] and the copper loss at the URDF effort limit
#: as a fraction of the rated power effort x velocity [-].
NOMINAL_MOTOR_SPEED = 3000 * 2 * math.pi / 60
NOMINAL_VOLTAGE = 48.0
NOMINAL_GEAR_EFFICIENCY = 0.9
NOMINAL_COPPER_FRACTION = 0.1
#: The limits assumed where the URDF gives none (zero or non-finite): [N m], [rad/s].
FALLBACK_EFFORT, FALLBACK_VELOCITY = 100.0, math.pi


def nominal_motor(joint: str, effort: float, velocity: float) -> Motor:
    """The nominal motor of a joint with URDF limits ``effort`` [N m] and ``velocity``
    [rad/s] (:data:`NOMINAL_MOTOR_SPEED` etc.; the fallbacks where a limit is missing)."""
    effort = effort if math.isfinite(effort) and 0 < effort < 1e12 else FALLBACK_EFFORT
    velocity = velocity if math.isfinite(velocity) and 0 < velocity < 1e12 else FALLBACK_VELOCITY
    G = NOMINAL_MOTOR_SPEED / velocity
    k_t = NOMINAL_VOLTAGE / NOMINAL_MOTOR_SPEED
    current = effort / (G * NOMINAL_GEAR_EFFICIENCY * k_t)
    R = NOMINAL_COPPER_FRACTION * effort * velocity / current**2
    return Motor(joint, G, k_t, R, NOMINAL_GEAR_EFFICIENCY)


@dataclass(frozen=True)
class Electric(Drive):
    """A motor and gearbox per joint (docs/physics.md, "Drives", (P60)-(P61)): motor torque
    tau / (G eta_g) driving and tau eta_g / G braking, speed G dq, current tau_m / k_t;
    electrical power tau_m G dq + R i^2, clipped at 0 without regeneration. No chambers: the
    pressures are NaN and always feasible.

    Attributes:
        regeneration: The motors feed braking power back to the source.
        motors: The motors the TOML names; the other joints get :func:`nominal_motor`.
    """

    regeneration: bool
    motors: tuple[Motor, ...]

    @property
    def pressure_bounds(self) -> tuple[float, float]:
        """(-inf, inf): no chamber pressure to bound."""
        return -math.inf, math.inf

    def pressures_feasible(self, pA: np.ndarray, pB: np.ndarray) -> np.ndarray:
        """True everywhere (no chambers)."""
        return np.ones(np.shape(pA), dtype=bool)

    def motors_of(self, arm: Arm) -> tuple[tuple[Motor, ...], tuple[bool, ...]]:
        """The motor of each actuator's joint, in actuator order, and which are nominal."""
        named = {m.joint: m for m in self.motors}
        model, out = arm.model, []
        for i, act in enumerate(arm.actuators):
            j = arm.joint_v[i]
            nominal = nominal_motor(
                act.joint, float(model.effortLimit[j]), float(model.velocityLimit[j])
            )
            out.append(named.get(act.joint, nominal))
        return tuple(out), tuple(a.joint not in named for a in arm.actuators)

    def state(self, arm: Arm, F: np.ndarray, v: np.ndarray, tau=None, dq=None) -> Hydraulics:
        """(P60)-(P61) per joint motor from ``tau`` and ``dq``; gear loss P_shaft - tau dq,
        copper loss R i^2, braking loss what the source cannot take back.

        Raises:
            ConfigError: ``tau`` or ``dq`` not given.
        """
        if tau is None or dq is None:
            raise ConfigError("the electric drive needs the joint torques and rates (tau, dq)")
        tau, w = np.asarray(tau, float), np.asarray(dq, float)
        motors, _ = self.motors_of(arm)
        G, k_t, R, eta = (np.array([getattr(m, k) for m in motors]) for k in _MOTOR_FIELDS)
        P_mech = tau * w
        tau_m = tau * _mode_factor(P_mech, eta) / G
        P_shaft = tau_m * G * w
        copper = R * (tau_m / k_t) ** 2
        P_supply, braking = _source_power(P_shaft + copper, self.regeneration)
        gain = np.where(braking == 0, tau_m * G, 0.0)
        nan, ones, zero = np.full(tau.shape, np.nan), np.ones(arm.n), np.zeros(arm.n)
        return Hydraulics(
            direction=motion_direction(w),
            pA=nan,
            pB=nan,
            Q=nan,
            P_mech=P_mech,
            P_hyd=nan,
            P_pump=nan,
            pressure_ok=np.ones(tau.shape, dtype=bool),
            cap_area=ones,
            annulus_area=ones,
            bernoulli_cap=zero,
            bernoulli_rod=zero,
            P_supply=P_supply,
            p_supply=None,
            losses=_losses(tau.shape, gear=P_shaft - P_mech, copper=copper, braking=braking),
            power_gain=gain,
        )

    def power_pressure(self, hyd: Hydraulics, variant: str = "supply") -> np.ndarray:
        """The power per unit joint rate at the sample's torques, ``power_gain`` [N m]
        ("supply"; the unit area makes K_L = diag(P_p) S, (P62)); there is no "chamber".

        Raises:
            ConfigError: ``variant`` is not "supply".
        """
        if variant != "supply":
            raise ConfigError(
                f"the electric drive has no chamber pressure: power pressure {variant!r} needs a "
                "hydraulic drive; use supply",
                params=("power_pressure",),
            )
        return hyd.power_gain

    def rate_map(self, arm: Arm, D: np.ndarray) -> np.ndarray:
        """The joint rates of the motors' joints: S with S[:, i, joint_v[i]] = 1."""
        S = np.zeros(np.shape(D))
        S[:, np.arange(arm.n), arm.joint_v] = 1.0
        return S

    def unloaded_power_per_speed(self, arm: Arm, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Zero: with no load the motors draw no power (tau = 0 in (P61))."""
        zero = np.zeros(len(G))
        return zero, zero


_MOTOR_FIELDS = ("gear_ratio", "torque_constant", "resistance", "gear_efficiency")

#: The drive model of each ``[circuit]`` kind.
_DRIVES: dict[str, type[Drive]] = dict(
    zip(DRIVE_KINDS, (ConstantPressure, LoadSensing, DisplacementControl, Electric), strict=True)
)


def drive_model(circuit: Circuit) -> Drive:
    """The drive model of an actuators TOML's ``[circuit]`` table (by its ``kind``; the
    paper's circuit: :class:`ConstantPressure`)."""
    return _DRIVES[circuit.kind].from_circuit(circuit)


def drive_of(arm: Arm) -> Drive:
    """The drive model of ``arm`` (of its ``[circuit]`` table)."""
    return drive_model(arm.circuit)


def with_drive(arm: Arm, kind: str, overrides: dict | Circuit | None = None) -> Arm:
    """``arm`` driven by the drive ``kind`` (one of :data:`DRIVE_KINDS`).

    ``overrides``: ``[circuit]`` keys with TOML values (e.g. ``{"margin": 1e6}``), validated as
    in a file, applied to the arm's circuit; or a whole :class:`Circuit` (e.g. another TOML's)
    used instead of it. Either way its ``kind`` becomes ``kind``.

    Raises:
        ConfigError: An unknown kind, key or a bad value (one line, naming it).
    """
    if isinstance(overrides, Circuit):
        base, table = overrides, {}
    else:
        base, table = arm.circuit, dict(overrides or {})
    return replace(arm, circuit=circuit_with(base, {**table, "kind": kind}, f"drive {kind!r}"))
