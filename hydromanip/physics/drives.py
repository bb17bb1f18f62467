"""The drive models (docs/physics.md, "Hydraulic circuit" and "Drives"): what powers the
actuators, from the wall socket, and the one place each of their assumptions lives.

A drive model is a :class:`Drive`; the paper's is :class:`ConstantPressure` (a constant-pressure
pump and a symmetric 4-way valve with matched orifices per actuator); the others are
:class:`FixedPump`, :class:`LoadSensing`, :class:`DisplacementControl` and :class:`Electric`,
selected by the ``[circuit]`` table's ``kind`` (:data:`DRIVE_KINDS`; :func:`with_drive` puts
another drive on an arm). Built once per arm from its ``[circuit]`` table (:func:`drive_of`), a
drive gives, per sample and per actuator:

- the chamber pressures pA, pB, the inlet flow Q, the friction, the mechanical, inlet-hydraulic
  and supply powers, the pump pressure, the electrical power at the supply and the losses by
  kind (:meth:`Drive.state`, a :class:`Hydraulics`; the loss laws:
  :mod:`hydromanip.physics.losses`);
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
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from hydromanip.errors import ConfigError
from hydromanip.model.actuators import (
    CIRCUIT_KINDS,
    NO_FRICTION,
    Circuit,
    Motor,
    Stage,
    circuit_with,
)
from hydromanip.physics.losses import (
    FrictionArrays,
    bus_power,
    clip_braking,
    friction_arrays,
    friction_force,
    leakage_flow,
    leakage_power,
    solve_friction,
    stage_gain,
    stage_input,
)

if TYPE_CHECKING:
    from hydromanip.model.arm import Arm

#: The drive models by name (the ``[circuit]`` kinds), in the order of docs/physics.md.
DRIVE_KINDS = CIRCUIT_KINDS

#: Where the electrical power that the arm does not take goes (docs/physics.md §14.1): across
#: the metering valves and compensators, across the relief valve, through leaks, in the seals
#: and joints, in the pumps, in the electric motors (of the pumps; the joint motors' idle
#: draw), in the gearboxes, in the motor windings, in the charge circuit, in the supply
#: electronics, and braking power the source cannot take back.
LOSS_KINDS = (
    "throttling",
    "relief",
    "leakage",
    "friction",
    "pump",
    "motor",
    "gear",
    "copper",
    "charge",
    "supply",
    "braking",
)

#: Relative slack on the pressure bounds, for round-off only [-] (of the supply pressure).
PRESSURE_RTOL = 1e-9

#: The power pressure variants of :meth:`Drive.power_pressure`.
POWER_PRESSURES = ("supply", "chamber")

#: Where an energy is counted (``--energy``): at the electrical supply (the wall socket), or
#: at the paper's source (``P_supply``: the pump's p_s Q for the paper's circuit).
ENERGY_BOUNDARIES = ("electric", "supply")


def boundary_power(hyd: Hydraulics, energy: str) -> np.ndarray:
    """The arm's total power at the boundary ``energy`` (one of :data:`ENERGY_BOUNDARIES`) [W],
    (N,): ``P_electric``, or the sum of ``P_supply`` over the actuators.

    Raises:
        ConfigError: ``energy`` is not one of :data:`ENERGY_BOUNDARIES`.
    """
    if energy == "electric":
        return hyd.P_electric
    if energy == "supply":
        return hyd.P_supply.sum(axis=1)
    raise ConfigError(
        f"energy {energy!r} is not one of: {', '.join(ENERGY_BOUNDARIES)}", params=("energy",)
    )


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


#: Metadata key of a drive field that is sized from the task, not read from the ``[circuit]``
#: table (:meth:`Drive.for_task`).
TASK_SIZED = "task_sized"


class TaskPeaks(NamedTuple):
    """What a drive sizes from its whole task (docs/physics.md §14.11), gathered chunk by chunk
    of a long run.

    Attributes:
        samples: Samples seen.
        tau_square_sum: Sum over the samples of each actuator joint's torque squared
            [N^2 m^2], (n,).
        dq_peak: Largest |joint rate| of each actuator's joint [rad/s], (n,).
        demand_peak: A fixed pump's largest flow demand [m^3/s] (0 for other drives).
    """

    samples: int
    tau_square_sum: np.ndarray
    dq_peak: np.ndarray
    demand_peak: float = 0.0

    def merge(self, other: TaskPeaks) -> TaskPeaks:
        """The peaks of both sets of samples."""
        return TaskPeaks(
            self.samples + other.samples,
            self.tau_square_sum + other.tau_square_sum,
            np.maximum(self.dq_peak, other.dq_peak),
            max(self.demand_peak, other.demand_peak),
        )


@dataclass(frozen=True)
class Hydraulics:
    """The state of a drive at every sample, shape (N, n) each (the per-actuator constants (n,),
    the arm's totals (N,)).

    Named for the paper's circuit; every drive returns one. An electric drive has no chambers:
    its pA, pB, Q, P_hyd and P_pump are NaN and its areas 1 (its actuator rate is the joint
    rate).

    Attributes:
        direction: +1 extension, -1 retraction (see :func:`motion_direction`).
        pA: Cap-side pressure [Pa].
        pB: Rod-side pressure [Pa].
        Q: Inlet flow [m^3/s] (A_A v into the cap side, A_B |v| into the rod side, plus the
            piston leakage).
        P_mech: Mechanical power F v (tau dq for the electric drive's joint motors) [W].
        P_hyd: Hydraulic power at the inlet p_in Q [W].
        P_pump: Power the pump delivers [W] (p_s Q for a constant-pressure supply); P_supply for
            every hydraulic drive, NaN for the electric one.
        pressure_ok: The pressures are within the drive's bounds (else saturation or
            cavitation), and a fixed pump covers the demand; see :meth:`Drive.pressures_feasible`.
        cap_area, annulus_area: A_A and A_B of each actuator [m^2], shape (n,).
        bernoulli_cap, bernoulli_rod: K_b of each actuator's cap and rod side [Pa s^2/m^2]
            (eqs. 8-11), shape (n,); zero for the drives without metering valves.
        P_supply: The power each actuator draws at the source as the paper counts it [W]
            (P56): its section's p_supply Q (valve drives), its pump's shaft (displacement
            control), its motor's terminals (electric).
        p_supply: The pump pressure [Pa], (N,), or None where there is no single one
            (displacement control: a pump per actuator; electric).
        losses: By each of :data:`LOSS_KINDS`, [W], (N,) totals over the actuators; >= 0
            wherever the pressures are feasible, and with P_mech they add up to P_electric
            (P57).
        power_gain: dP_supply/dr at the sample's loads (and friction), r the actuator rate (rod
            speed, or the joint rate for the electric drive) [W s/m or W s/rad]: the diagonal of
            the linear power map (P62).
        F_friction: Friction of each actuator [N] (a torque [N m] for rotary actuators and
            motors), along the motion: the chambers (or motor) push F + F_friction (P71).
        P_electric: Power drawn at the electrical supply [W], (N,) (P57).
        P_electric_actuators: Each actuator's own electrical drive [W], (N, n), before the bus
            (displacement control, electric); None for a central pump.
        sized: What was sized from the task, and how (one line each; docs/physics.md §14.11).
        motors: The joint motors of the electric drive (named or sized), else empty.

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
    F_friction: np.ndarray
    P_electric: np.ndarray
    P_electric_actuators: np.ndarray | None = None
    sized: tuple[str, ...] = ()
    motors: tuple[Motor, ...] = ()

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
        """Power throttled across the valves [W], (N,); >= 0 wherever the pressures are
        feasible."""
        return self.losses["throttling"]


def bernoulli_ratio(hyd: Hydraulics, P_p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """K_b v^2 / P_p [-], (N, n): how far the nonlinear power map is from the linear one (0
    where K_b v^2 = 0, as for the drives without a Bernoulli term)."""
    num = hyd.K_b * v**2
    return np.divide(num, P_p, out=np.zeros(num.shape), where=num != 0)


def _losses(N: int, **given: np.ndarray) -> dict[str, np.ndarray]:
    """The losses of every kind of :data:`LOSS_KINDS`, (N,) each: those ``given``, read-only
    zeros else."""
    zero = np.broadcast_to(np.float64(0.0), (N,))
    return {kind: given.get(kind, zero) for kind in LOSS_KINDS}


class _Chain(NamedTuple):
    """The electrical side of a central pump (:func:`_central_chain`), (N,) each [W]."""

    P_electric: np.ndarray
    losses: dict[str, np.ndarray]


def _central_chain(P_h: np.ndarray, pump: Stage, motor: Stage, supply: Stage) -> _Chain:
    """One pump delivering ``P_h`` [W] (N,), driven by one electric motor on the supply
    electronics: each a Willans line (P70), idle power at every sample (docs/physics.md
    §14.7)."""
    shaft = stage_input(pump, P_h)
    motor_in = stage_input(motor, shaft)
    P_electric = stage_input(supply, motor_in)
    losses = {"pump": shaft - P_h, "motor": motor_in - shaft, "supply": P_electric - motor_in}
    return _Chain(P_electric, losses)


def valve_pressures(
    F: np.ndarray,
    direction: np.ndarray,
    cap_area: np.ndarray | float,
    annulus_area: np.ndarray | float,
    p_s: np.ndarray | float,
    p_t: float,
) -> tuple[np.ndarray, np.ndarray]:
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
        # Every concrete drive is a dataclass (the abstract base is not); what a drive sizes
        # from its task (``TASK_SIZED``) is not in the table.
        names = [f.name for f in fields(cls) if not f.metadata.get(TASK_SIZED)]  # type: ignore[arg-type]
        return cls(**{name: getattr(circuit, name) for name in names})

    def task_peaks(
        self, arm: Arm, F: np.ndarray, v: np.ndarray, tau: np.ndarray, dq: np.ndarray
    ) -> TaskPeaks | None:
        """What this drive sizes from the task, over the samples given (one chunk of a run):
        None for a drive that sizes nothing; :meth:`TaskPeaks.merge` combines chunks."""
        return None

    def for_task(self, arm: Arm, peaks: TaskPeaks) -> Drive:
        """The drive sized for the whole task of ``peaks`` (:meth:`task_peaks` over every
        chunk): its :meth:`state` on any chunk is that of the whole run's state on it."""
        return self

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
    def electric_gain(self) -> float:
        """dP_electric/dP_supply where the power flows forward [-]: the inverse product of the
        stages' efficiencies between the source and the supply (the idle powers do not grow
        with the power; docs/physics.md §14.7)."""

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


class _Sections(NamedTuple):
    """The cylinders of a hydraulic drive at the pressures of its law (N, n) each.

    Attributes:
        direction, ext: The direction of motion and its extension mask.
        A_A, A_B: The areas (n,); A_in the inlet area (N, n).
        pA, pB: Chamber pressures [Pa].
        F_f: Friction [N] (P71).
        Q: Inlet flow A_in |v| + C_i (p_in - p_out) [m^3/s] (P72).
        leak: Piston leakage power C_i (p_in - p_out)^2 [W].
    """

    direction: np.ndarray
    ext: np.ndarray
    A_A: np.ndarray
    A_B: np.ndarray
    A_in: np.ndarray
    pA: np.ndarray
    pB: np.ndarray
    F_f: np.ndarray
    Q: np.ndarray
    leak: np.ndarray


@dataclass(frozen=True)
class _HydraulicDrive(Drive):
    """What the hydraulic drives share: a tank at p_t, a relief (or supply) pressure p_s, the
    oil and the cylinder ports, the actuators' seals and leaks, the pump's motor and the supply
    electronics.

    Attributes:
        supply_pressure: p_s [Pa]: the constant supply, or the relief setting.
        tank_pressure: p_t [Pa], below p_s.
        density: Oil density rho [kg/m^3].
        port_area: Cross-section of each cylinder port [m^2].
        ideal: Every loss off: no friction, no leakage (the stages come ideal from
            :func:`drive_model`).
        valve_leakage: C_v of each valve's spool to tank [m^3/(s Pa)] (P72).
        pump, motor, supply: The conversion stages (P70).
        regeneration: The supply takes braking power back.
        bus: "per_actuator" or "shared" (P73).
    """

    supply_pressure: float
    tank_pressure: float
    density: float
    port_area: float
    ideal: bool = field(default=False, kw_only=True)
    valve_leakage: float = field(default=0.0, kw_only=True)
    pump: Stage = field(default=Stage(), kw_only=True)
    motor: Stage = field(default=Stage(), kw_only=True)
    supply: Stage = field(default=Stage(), kw_only=True)
    regeneration: bool = field(default=False, kw_only=True)
    bus: str = field(default="per_actuator", kw_only=True)

    @property
    def pressure_bounds(self) -> tuple[float, float]:
        """(p_t, p_s) [Pa]."""
        return self.tank_pressure, self.supply_pressure

    def bernoulli(self, arm: Arm) -> tuple[np.ndarray, np.ndarray]:
        """K_b for flow into the cap side and into the rod side [Pa s^2/m^2] (eqs. 8-11), (n,)
        each: K_b = rho (A_pist^2 - A_port^2) / (2 A_port^2), zero for rotary actuators (no
        piston)."""
        rho, port = self.density, self.port_area
        cap, rod = (
            np.where(arm.is_cylinder, rho * (a**2 - port**2) / (2 * port**2), 0.0)
            for a in (arm.cap_area, arm.annulus_area)
        )
        return cap, rod

    def pressures_feasible(self, pA: np.ndarray, pB: np.ndarray) -> np.ndarray:
        """p_t <= pA, pB <= p_s, each bound widened by PRESSURE_RTOL p_s for round-off."""
        slack = PRESSURE_RTOL * self.supply_pressure
        lo, hi = self.tank_pressure - slack, self.supply_pressure + slack
        return (np.minimum(pA, pB) >= lo) & (np.maximum(pA, pB) <= hi)

    def electric_gain(self) -> float:
        """1 / (eta_pump eta_motor eta_supply): each pump, its motor and the supply in series."""
        return 1.0 / (self.pump.efficiency * self.motor.efficiency * self.supply.efficiency)

    def actuator_losses(self, arm: Arm) -> tuple[FrictionArrays, np.ndarray]:
        """The friction coefficients (the pressure term on the cylinders only) and the piston
        leakage C_i [m^3/(s Pa)] (n,) of the arm's actuators; none with ``ideal``."""
        acts = [NO_FRICTION if self.ideal else a.friction for a in arm.actuators]
        C = np.array([0.0 if self.ideal else a.leakage for a in arm.actuators])
        return friction_arrays(acts, np.asarray(arm.is_cylinder)), C

    def _inlet(self, arm: Arm, v: np.ndarray):
        """direction, ext mask, A_A, A_B (n,), A_in, A_out (N, n) of rod velocities ``v``."""
        direction = motion_direction(v)
        ext = direction > 0
        A_A, A_B = np.asarray(arm.cap_area, float), np.asarray(arm.annulus_area, float)
        return direction, ext, A_A, A_B, np.where(ext, A_A, A_B), np.where(ext, A_B, A_A)

    def _sections(self, arm: Arm, F: np.ndarray, v: np.ndarray, law) -> _Sections:
        """The pressures of ``law`` with the friction solved together with them, the inlet
        flows and the piston leakage (docs/physics.md §14.8-§14.9).

        ``law(F_pushed, ext, A_in, A_out)`` gives (p_in, p_out, d(p_in + p_out)/dF_pushed) of
        the force the chambers push, affine in it."""
        direction, ext, A_A, A_B, A_in, A_out = self._inlet(arm, v)
        fr, C = self.actuator_losses(arm)
        p_in, p_out, dS = law(F, ext, A_in, A_out)
        F_f = solve_friction(fr, v, F, p_in + p_out, dS)
        p_in, p_out, _ = law(F + F_f, ext, A_in, A_out)
        dp = p_in - p_out
        Q = A_in * np.abs(v) + leakage_flow(C, dp)
        pA, pB = np.where(ext, p_in, p_out), np.where(ext, p_out, p_in)
        return _Sections(direction, ext, A_A, A_B, A_in, pA, pB, F_f, Q, leakage_power(C, dp))

    def _valve_state(self, arm, F, v, sec: _Sections, p_feed, **extra) -> Hydraulics:
        """The state of valve-controlled sections fed at ``p_feed`` [Pa] ((N,) or scalar), with
        the central pump delivering P_h = p_feed (sum Q + n C_v (p_feed - p_t)) [W] plus the
        relief's share where ``extra`` gives it (``relief``, ``ok``, ``sized``) (P70, P72).
        Throttling is all that the sections draw and neither the piston, the seals nor the
        leaks take."""
        p = np.broadcast_to(np.asarray(p_feed, float), (len(F),))
        P_mech = F * v
        P_supply = p[:, None] * sec.Q
        valve_leak = arm.n * p * leakage_flow(self.valve_leakage, p - self.tank_pressure)
        friction = sec.F_f * v
        throttling = P_supply - P_mech - friction - sec.leak
        relief = extra.get("relief", np.zeros(len(F)))
        chain = _central_chain(
            P_supply.sum(axis=1) + valve_leak + relief, self.pump, self.motor, self.supply
        )
        kb_cap, kb_rod = self.bernoulli(arm)
        ok = self.pressures_feasible(sec.pA, sec.pB) & extra.get("ok", True)
        losses = _losses(
            len(F),
            throttling=throttling.sum(axis=1),
            relief=relief,
            leakage=sec.leak.sum(axis=1) + valve_leak,
            friction=friction.sum(axis=1),
            **chain.losses,
        )
        return Hydraulics(
            direction=sec.direction,
            pA=sec.pA,
            pB=sec.pB,
            Q=sec.Q,
            P_mech=P_mech,
            P_hyd=np.where(sec.ext, sec.pA, sec.pB) * sec.Q,
            P_pump=P_supply,
            pressure_ok=ok,
            cap_area=sec.A_A,
            annulus_area=sec.A_B,
            bernoulli_cap=kb_cap,
            bernoulli_rod=kb_rod,
            P_supply=P_supply,
            p_supply=np.array(p),
            losses=losses,
            power_gain=p[:, None] * sec.A_in,
            F_friction=sec.F_f,
            P_electric=chain.P_electric,
            sized=extra.get("sized", ()),
        )


@dataclass(frozen=True)
class ConstantPressure(_HydraulicDrive):
    """The paper's circuit (docs/physics.md, "Valve law"): a pump holding the supply
    pressure p_s, a tank at p_t, and per actuator a symmetric 4-way valve with matched
    orifices (the same opening and discharge coefficient on the supply and the return path).
    """

    def chamber_pressures(
        self,
        F: np.ndarray,
        direction: np.ndarray,
        cap_area: np.ndarray | float,
        annulus_area: np.ndarray | float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Chamber pressures pA, pB [Pa] at the supply pressure: :func:`valve_pressures`."""
        return valve_pressures(
            F, direction, cap_area, annulus_area, self.supply_pressure, self.tank_pressure
        )

    def _law(self, F, ext, A_in, A_out):
        """(p_in, p_out, d(p_in + p_out)/dF) of the valve law at p_s (:func:`valve_pressures`):
        p_in + p_out = p_s + c p_t + (1 - c) p_out, dp_out/dF = -s / (c A_in + A_out)."""
        direction = np.where(ext, 1.0, -1.0)
        A_A, A_B = np.where(ext, A_in, A_out), np.where(ext, A_out, A_in)
        pA, pB = self.chamber_pressures(F, direction, A_A, A_B)
        c = (A_in / A_out) ** 2
        dS = -(1.0 - c) * direction / (c * A_in + A_out)
        return np.where(ext, pA, pB), np.where(ext, pB, pA), dS

    def state(
        self,
        arm: Arm,
        F: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray | None = None,
        dq: np.ndarray | None = None,
    ) -> Hydraulics:
        """Pressures by :meth:`chamber_pressures` of F + F_friction; inlet flow
        Q = A_in |v| + C_i (p_in - p_out); P_pump = P_supply = p_s Q (the pump delivers the
        inlet flow at the supply pressure); the pump also feeds the valves' leakage; then the
        pump, motor and supply stages (docs/physics.md §14.7)."""
        F, v = np.asarray(F, float), np.asarray(v, float)
        sec = self._sections(arm, F, v, self._law)
        return self._valve_state(arm, F, v, sec, self.supply_pressure)

    def _supply_power_pressure(self, hyd: Hydraulics) -> np.ndarray:
        """The supply pressure: then K_L dq is the signed pump power per actuator (a read-only
        broadcast of the constant: no memory per sample)."""
        return np.broadcast_to(np.float64(self.supply_pressure), hyd.pA.shape)

    def unloaded_power_per_speed(self, arm: Arm, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`_valve_power_per_speed` at the supply pressure."""
        return _valve_power_per_speed(arm, G, self.supply_pressure)


#: Relative slack on a fixed pump's flow against the demand, for round-off only [-].
FLOW_RTOL = 1e-9


def _pump_line(flow: float) -> str:
    """What a fixed pump sized from the task states (``Hydraulics.sized``)."""
    return f"fixed pump: pump_flow = the task's peak demand, {flow:.6g} m^3/s"


@dataclass(frozen=True)
class FixedPump(ConstantPressure):
    """A fixed-displacement pump at constant speed (docs/physics.md §14.12): it delivers
    ``pump_flow`` at p_s through a relief valve; the valves are the paper's. P_h = p_s x
    pump_flow at every sample; the relief loses what the sections and the valve leaks do not
    take. A sample whose demand exceeds pump_flow is infeasible.

    Attributes:
        pump_flow: Delivered flow [m^3/s]; None: the task's peak demand (sized, and said so).
    """

    pump_flow: float | None
    sized_as: tuple[str, ...] = field(default=(), kw_only=True, metadata={TASK_SIZED: True})

    def _demand(self, arm: Arm, sec: _Sections) -> np.ndarray:
        """The pump's flow demand [m^3/s], (N,): the sections' inlet flows and the valves'
        leakage."""
        leak = leakage_flow(self.valve_leakage, self.supply_pressure - self.tank_pressure)
        return sec.Q.sum(axis=1) + arm.n * leak

    def task_peaks(self, arm, F, v, tau, dq) -> TaskPeaks | None:
        """The peak demand, where ``pump_flow`` is sized from the task."""
        if self.pump_flow is not None:
            return None
        demand = self._demand(arm, self._sections(arm, np.asarray(F, float), v, self._law))
        peak = float(demand.max()) if len(demand) else 0.0
        return TaskPeaks(len(demand), np.zeros(arm.n), np.zeros(arm.n), peak)

    def for_task(self, arm: Arm, peaks: TaskPeaks) -> Drive:
        if self.pump_flow is not None:
            return self
        return replace(self, pump_flow=peaks.demand_peak, sized_as=(_pump_line(peaks.demand_peak),))

    def state(
        self,
        arm: Arm,
        F: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray | None = None,
        dq: np.ndarray | None = None,
    ) -> Hydraulics:
        """As :class:`ConstantPressure`, with the pump's flow fixed and the rest relieved."""
        F, v = np.asarray(F, float), np.asarray(v, float)
        sec = self._sections(arm, F, v, self._law)
        p_s = self.supply_pressure
        demand = self._demand(arm, sec)
        flow = self.pump_flow
        sized = self.sized_as
        if flow is None:
            flow = float(demand.max()) if len(demand) else 0.0
            sized = (_pump_line(flow),)
        ok = demand <= flow * (1 + FLOW_RTOL)
        relief = p_s * (flow - demand)
        return self._valve_state(arm, F, v, sec, p_s, relief=relief, ok=ok[:, None], sized=sized)


@dataclass(frozen=True)
class LoadSensing(_HydraulicDrive):
    """A load-sensing pump (docs/physics.md §14.2, (P58)): each section's pressure compensator
    holds its meter-in drop at the margin, so a symmetric spool drops margin (A_out/A_in)^2 on
    its meter-out edge; the pump delivers the highest inlet pressure plus the margin, up to the
    relief setting p_s, and ``standby_pressure`` while nothing moves; the compensators of the
    other sections throttle the rest.

    Attributes:
        margin: Pressure above the highest need [Pa], >= 0.
        standby_pressure: Pump pressure while no actuator moves [Pa].
    """

    margin: float
    standby_pressure: float

    def _law(self, F, ext, A_in, A_out):
        """(p_in, p_out, d(p_in + p_out)/dF) of a compensated section (P58):
        p_out = p_t + margin (A_out/A_in)^2, p_in = (s F + A_out p_out) / A_in."""
        s = np.where(ext, 1.0, -1.0)
        p_out = self.tank_pressure + self.margin * (A_out / A_in) ** 2
        return (s * F + A_out * p_out) / A_in, np.broadcast_to(p_out, np.shape(F)), s / A_in

    def pump_pressure(self, p_in: np.ndarray, v: np.ndarray) -> np.ndarray:
        """p_LS = min(max_i p_in,i + margin, p_s) while any actuator moves, the standby
        pressure where none does [Pa], (N,) (P58)."""
        need = np.minimum(p_in.max(axis=1) + self.margin, self.supply_pressure)
        return np.where((v != 0).any(axis=1), need, self.standby_pressure)

    def state(
        self,
        arm: Arm,
        F: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray | None = None,
        dq: np.ndarray | None = None,
    ) -> Hydraulics:
        """The compensated sections' pressures (:meth:`_law` of F + F_friction), Q = A_in |v| +
        C_i (p_in - p_out), P_supply = P_pump = p_LS Q; the valves leak at p_LS; then the
        pump, motor and supply stages. A sample where an actuator needs more than the relief
        setting (p_in + margin > p_s) is infeasible."""
        F, v = np.asarray(F, float), np.asarray(v, float)
        sec = self._sections(arm, F, v, self._law)
        p_in = np.where(sec.ext, sec.pA, sec.pB)
        p_ls = self.pump_pressure(p_in, v)
        slack = PRESSURE_RTOL * self.supply_pressure
        ok = p_in + self.margin <= self.supply_pressure + slack
        return self._valve_state(arm, F, v, sec, p_ls, ok=ok)

    def _supply_power_pressure(self, hyd: Hydraulics) -> np.ndarray:
        """p_LS of each sample for every actuator."""
        assert hyd.p_supply is not None  # this drive's hydraulics always carry their p_LS
        return np.broadcast_to(hyd.p_supply[:, None], hyd.pA.shape)

    def unloaded_power_per_speed(self, arm: Arm, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`_valve_power_per_speed` at p_LS of zero forces, the larger need of the two
        directions (p_in = r p_t + margin r^3, r = A_out / A_in), at most p_s: an upper bound
        where the actuators' needs differ."""
        A_A, A_B = np.asarray(arm.cap_area, float), np.asarray(arm.annulus_area, float)
        r = np.maximum(A_B / A_A, A_A / A_B).max()
        need = r * self.tank_pressure + self.margin * r**3 + self.margin
        return _valve_power_per_speed(arm, G, float(min(need, self.supply_pressure)))


def _dc_pressures(F_pushed, A_A, A_B, p_c, a_high):
    """(pA, pB) [Pa] of a closed circuit with the low side at p_c: A high where ``a_high``."""
    pA = np.where(a_high, (F_pushed + A_B * p_c) / A_A, p_c)
    pB = np.where(a_high, p_c, (A_A * p_c - F_pushed) / A_B)
    return pA, pB


@dataclass(frozen=True)
class DisplacementControl(_HydraulicDrive):
    """A variable pump/motor per cylinder in a closed circuit (docs/physics.md §14.3, (P59)):
    no valve; the low chamber at the charge pressure p_c. Each unit's hydraulic power is
    (F + F_f) v - p_c (A_A - A_B) v + C_i (pA - pB)^2, four-quadrant through its pump (its
    efficiency is ``pump_efficiency``) and motor stages (braking power passes the pump only
    with recuperation); the arm's one charge pump makes up the summed differential flow, and
    the charge relief loses the excess.

    Attributes:
        recuperation: The pumps take braking power back to their motors.
        p_charge: p_c [Pa] (``[circuit.charge] pressure``, else tank_pressure).
        charge: The charge pump's stage (counted where p_c > 0).
    """

    recuperation: bool
    p_charge: float = field(default=0.0, kw_only=True)
    charge: Stage = field(default=Stage(), kw_only=True)

    @property
    def pressure_bounds(self) -> tuple[float, float]:
        """(min(p_t, p_c), p_s) [Pa]: the low side sits at p_c."""
        return min(self.tank_pressure, self.p_charge), self.supply_pressure

    def pressures_feasible(self, pA: np.ndarray, pB: np.ndarray) -> np.ndarray:
        """min(p_t, p_c) <= pA, pB <= p_s, widened by PRESSURE_RTOL p_s for round-off."""
        lo, hi = self.pressure_bounds
        slack = PRESSURE_RTOL * self.supply_pressure
        return (np.minimum(pA, pB) >= lo - slack) & (np.maximum(pA, pB) <= hi + slack)

    def _sides(self, arm: Arm, F: np.ndarray, v: np.ndarray):
        """(pA, pB, F_f, a_high) with the friction solved on the side that is high: A where
        F + F_f >= p_c (A_A - A_B). The balance F + F_f(F_pushed) = F_pushed is monotone in
        F_pushed, so its root is on A's side exactly where it is at the switch point (P59)."""
        fr, _ = self.actuator_losses(arm)
        A_A, A_B = np.asarray(arm.cap_area, float), np.asarray(arm.annulus_area, float)
        p_c = self.p_charge
        switch = p_c * (A_A - A_B)
        a_high = F + friction_force(fr, v, 2 * p_c) >= switch
        S0 = np.where(a_high, (F + A_B * p_c) / A_A + p_c, p_c + (A_A * p_c - F) / A_B)
        dS = np.where(a_high, 1 / A_A, -1 / A_B)
        F_f = solve_friction(fr, v, F, S0, dS)
        pA, pB = _dc_pressures(F + F_f, A_A, A_B, p_c, a_high)
        return pA, pB, F_f, a_high

    def state(
        self,
        arm: Arm,
        F: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray | None = None,
        dq: np.ndarray | None = None,
    ) -> Hydraulics:
        """Pressures by :meth:`_sides`; Q = A_in |v| + C_i |pA - pB|; P_supply = P_pump = each
        pump's shaft power (clipped at 0 without recuperation), then each unit's motor, the
        charge pump and the bus of the supply (P59, P70, P73). Infeasible where a chamber
        leaves [min(p_t, p_c), p_s]."""
        F, v = np.asarray(F, float), np.asarray(v, float)
        direction, ext, A_A, A_B, A_in, _ = self._inlet(arm, v)
        _, C = self.actuator_losses(arm)
        pA, pB, F_f, _ = self._sides(arm, F, v)
        p_c, dA = self.p_charge, A_A - A_B
        leak = leakage_power(C, pA - pB)
        P_h = (F + F_f) * v - p_c * dA * v + leak
        shaft = stage_input(self.pump, P_h)
        P_supply, pump_braking = clip_braking(shaft, self.recuperation)
        unit = stage_input(self.motor, P_supply)
        draw = (dA * v).sum(axis=1)
        charge_hyd = p_c * np.maximum(draw, 0.0)
        charge_in = stage_input(self.charge, charge_hyd) if p_c > 0 else charge_hyd
        bus = bus_power(
            np.column_stack([unit, charge_in]), self.supply, self.regeneration, self.bus
        )
        gain = (F + F_f - p_c * dA) * stage_gain(self.pump, P_h) * (pump_braking == 0)
        zero = np.zeros(arm.n)
        losses = _losses(
            len(F),
            leakage=leak.sum(axis=1),
            friction=(F_f * v).sum(axis=1),
            pump=(shaft - P_h).sum(axis=1),
            motor=(unit - P_supply).sum(axis=1),
            charge=charge_in - charge_hyd + p_c * np.maximum(-draw, 0.0),
            supply=bus.supply,
            braking=pump_braking.sum(axis=1) + bus.braking,
        )
        Q = A_in * np.abs(v) + leakage_flow(C, np.abs(pA - pB))
        return Hydraulics(
            direction=direction,
            pA=pA,
            pB=pB,
            Q=Q,
            P_mech=F * v,
            P_hyd=np.where(ext, pA, pB) * Q,
            P_pump=P_supply,
            pressure_ok=self.pressures_feasible(pA, pB),
            cap_area=A_A,
            annulus_area=A_B,
            bernoulli_cap=zero,
            bernoulli_rod=zero,
            P_supply=P_supply,
            p_supply=None,
            losses=losses,
            power_gain=gain,
            F_friction=F_f,
            P_electric=bus.P_electric,
            P_electric_actuators=unit,
        )

    def unloaded_power_per_speed(self, arm: Arm, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Zero: with no load the pumps deliver no power (F = 0 in (P59), p_c = 0)."""
        zero = np.zeros(len(G))
        return zero, zero


#: How a joint motor the TOML does not name is sized from the task (docs/physics.md §14.11):
#: rated motor speed [rad/s] (3000 rpm) reached at the task's peak joint rate, back-EMF at it
#: [V] (k_t = U / w_m), rated joint torque = SIZING_TORQUE_FACTOR x the task's RMS torque,
#: gearbox efficiency [-] (both ways), copper loss at the rated torque and the motor's idle
#: draw as fractions of the rated power (rated torque x peak rate) [-].
NOMINAL_MOTOR_SPEED = 3000 * 2 * math.pi / 60
NOMINAL_VOLTAGE = 48.0
SIZING_TORQUE_FACTOR = 1.5
NOMINAL_GEAR_EFFICIENCY = 0.9
NOMINAL_COPPER_FRACTION = 0.1
NOMINAL_IDLE_FRACTION = 0.05
#: The rated torque [N m] and joint rate [rad/s] of a joint the task neither loads nor moves.
FALLBACK_TORQUE, FALLBACK_RATE = 1.0, 1.0


def sized_motor(joint: str, tau: np.ndarray, dq: np.ndarray, ideal: bool = False) -> Motor:
    """The motor of a joint sized from its task: torques ``tau`` [N m] and rates ``dq``
    [rad/s] over the samples (:data:`SIZING_TORQUE_FACTOR` etc.; the fallbacks where the task
    gives zero). ``ideal``: the same gear and constant, lossless (R = 0, eta_g = 1, P0 = 0)."""
    rms = float(np.sqrt(np.mean(np.square(tau)))) if len(tau) else 0.0
    peak = float(np.abs(dq).max()) if len(dq) else 0.0
    return _motor_for(joint, rms, peak, ideal)


def _motor_for(joint: str, rms: float, peak: float, ideal: bool) -> Motor:
    """:func:`sized_motor` from the task's RMS torque [N m] and peak rate [rad/s]."""
    torque = SIZING_TORQUE_FACTOR * rms if rms > 0 else FALLBACK_TORQUE
    rate = peak if peak > 0 else FALLBACK_RATE
    G = NOMINAL_MOTOR_SPEED / rate
    k_t = NOMINAL_VOLTAGE / NOMINAL_MOTOR_SPEED
    if ideal:
        return Motor(joint, G, k_t, 0.0, 1.0)
    current = torque / (G * NOMINAL_GEAR_EFFICIENCY * k_t)
    R = NOMINAL_COPPER_FRACTION * torque * rate / current**2
    P0 = NOMINAL_IDLE_FRACTION * torque * rate
    return Motor(joint, G, k_t, R, NOMINAL_GEAR_EFFICIENCY, idle_power=P0)


def _motor_line(m: Motor) -> str:
    """What a motor sized from the task states (``Hydraulics.sized``)."""
    return (
        f"{m.joint}: motor sized from the task (rated torque {SIZING_TORQUE_FACTOR:g} x RMS, "
        f"3000 rpm at the peak rate): G = {m.gear_ratio:.4g}, k_t = {m.torque_constant:.4g} "
        f"N m/A, R = {m.resistance:.4g} ohm, P0 = {m.idle_power:.3g} W"
    )


def _ideal_motor(m: Motor) -> Motor:
    """``m`` without losses: R = 0, eta_g = eta_gb = 1, no idle power, no friction."""
    return Motor(m.joint, m.gear_ratio, m.torque_constant, 0.0, 1.0)


@dataclass(frozen=True)
class Electric(Drive):
    """A motor and gearbox per joint (docs/physics.md §14.4, (P60)-(P61)): the joint torque
    plus the joint's friction, tau_j; motor torque tau_j / (G eta_g) driving and
    tau_j eta_gb / G braking, speed G dq, current tau_m / k_t; each drive's electrical power
    tau_m G dq + R i^2 + P0, on the bus of the supply (P73). No chambers: the pressures are
    NaN and always feasible.

    Attributes:
        regeneration: The supply takes braking power back.
        motors: The motors the TOML names; the other joints' are sized from the task.
        supply: The supply stage (P70).
        bus: "per_actuator" or "shared".
        ideal: Every loss off (the motors lossless, sized ones too).
    """

    regeneration: bool
    motors: tuple[Motor, ...]
    supply: Stage = field(default=Stage(), kw_only=True)
    bus: str = field(default="per_actuator", kw_only=True)
    ideal: bool = field(default=False, kw_only=True)
    sized_as: tuple[str, ...] = field(default=(), kw_only=True, metadata={TASK_SIZED: True})

    def task_peaks(self, arm, F, v, tau, dq) -> TaskPeaks | None:
        """The joints' torque squares and peak rates, where a motor is sized from the task."""
        named = {m.joint for m in self.motors}
        if all(a.joint in named for a in arm.actuators):
            return None
        tau, w = np.asarray(tau, float), np.asarray(dq, float)
        peak = np.abs(w).max(axis=0) if len(w) else np.zeros(arm.n)
        return TaskPeaks(len(tau), np.square(tau).sum(axis=0), peak)

    def for_task(self, arm: Arm, peaks: TaskPeaks) -> Drive:
        """Every motor named: those sized from the task's RMS torque and peak rate, and the
        lines that say so (``sized_as``)."""
        named = {m.joint: m for m in self.motors}
        motors, lines = [], []
        for i, act in enumerate(arm.actuators):
            m = named.get(act.joint)
            if m is None:
                rms = math.sqrt(peaks.tau_square_sum[i] / peaks.samples) if peaks.samples else 0.0
                m = _motor_for(act.joint, rms, float(peaks.dq_peak[i]), self.ideal)
                lines.append(_motor_line(m))
            motors.append(m)
        return replace(self, motors=tuple(motors), sized_as=self.sized_as + tuple(lines))

    @property
    def pressure_bounds(self) -> tuple[float, float]:
        """(-inf, inf): no chamber pressure to bound."""
        return -math.inf, math.inf

    def pressures_feasible(self, pA: np.ndarray, pB: np.ndarray) -> np.ndarray:
        """True everywhere (no chambers)."""
        return np.ones(np.shape(pA), dtype=bool)

    def electric_gain(self) -> float:
        """1 / eta_supply: the motors' terminals are the source."""
        return 1.0 / self.supply.efficiency

    def motors_of(
        self, arm: Arm, tau: np.ndarray, dq: np.ndarray
    ) -> tuple[tuple[Motor, ...], tuple[str, ...]]:
        """The motor of each actuator's joint, in actuator order, and what was sized (one line
        each) from the task's joint torques ``tau`` and rates ``dq`` (N, n)."""
        named = {m.joint: m for m in self.motors}
        out, sized = [], []
        for i, act in enumerate(arm.actuators):
            m = named.get(act.joint)
            if m is None:
                m = sized_motor(act.joint, tau[:, i], dq[:, i], self.ideal)
                sized.append(_motor_line(m))
            out.append(_ideal_motor(m) if self.ideal else m)
        return tuple(out), self.sized_as + tuple(sized)

    def state(
        self,
        arm: Arm,
        F: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray | None = None,
        dq: np.ndarray | None = None,
    ) -> Hydraulics:
        """(P60)-(P61) per joint motor from ``tau`` and ``dq``; friction tau_f dq, gear loss
        tau_m G dq - tau_j dq, copper loss R i^2, motor loss P0; the supply's bus.

        Raises:
            ConfigError: ``tau`` or ``dq`` not given.
        """
        if tau is None or dq is None:
            raise ConfigError("the electric drive needs the joint torques and rates (tau, dq)")
        tau, w = np.asarray(tau, float), np.asarray(dq, float)
        motors, sized = self.motors_of(arm, tau, w)
        get = lambda key: np.array([getattr(m, key) for m in motors], float)  # noqa: E731
        G, k_t, R, P0 = (
            get("gear_ratio"),
            get("torque_constant"),
            get("resistance"),
            get("idle_power"),
        )
        fr = friction_arrays([m.friction for m in motors], np.zeros(arm.n, bool))
        tau_f = friction_force(fr, w, 0.0)
        tau_j = tau + tau_f
        tau_m = np.where(
            tau_j * w >= 0, tau_j / (G * get("gear_efficiency")), tau_j * get("gear_back") / G
        )
        P_shaft = tau_m * G * w
        copper = R * (tau_m / k_t) ** 2
        unit = P_shaft + copper + P0
        bus = bus_power(unit, self.supply, self.regeneration, self.bus)
        clipped = bus.parts != unit if self.bus == "per_actuator" else (bus.braking > 0)[:, None]
        nan, ones, zero = np.full(tau.shape, np.nan), np.ones(arm.n), np.zeros(arm.n)
        losses = _losses(
            len(tau),
            friction=(tau_f * w).sum(axis=1),
            gear=(P_shaft - tau_j * w).sum(axis=1),
            copper=copper.sum(axis=1),
            motor=np.broadcast_to(P0.sum(), (len(tau),)),
            supply=bus.supply,
            braking=bus.braking,
        )
        return Hydraulics(
            direction=motion_direction(w),
            pA=nan,
            pB=nan,
            Q=nan,
            P_mech=tau * w,
            P_hyd=nan,
            P_pump=nan,
            pressure_ok=np.ones(tau.shape, dtype=bool),
            cap_area=ones,
            annulus_area=ones,
            bernoulli_cap=zero,
            bernoulli_rod=zero,
            P_supply=bus.parts,
            p_supply=None,
            losses=losses,
            power_gain=np.where(clipped, 0.0, tau_m * G),
            F_friction=tau_f,
            P_electric=bus.P_electric,
            P_electric_actuators=unit,
            sized=sized,
            motors=motors,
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
        """Zero: with no load the motors draw no power per unit speed (tau = 0 in (P61); the
        idle draw does not grow with the speed)."""
        zero = np.zeros(len(G))
        return zero, zero


#: The drive model of each ``[circuit]`` kind.
_DRIVES: dict[str, type[Drive]] = dict(
    zip(
        DRIVE_KINDS,
        (ConstantPressure, FixedPump, LoadSensing, DisplacementControl, Electric),
        strict=True,
    )
)


def ideal_circuit(circuit: Circuit) -> Circuit:
    """``circuit`` with every loss off (docs/physics.md §14.13): ideal stages, no valve
    leakage, pump_efficiency 1, no charge circuit (p_c = p_t, as the paper's), lossless motors;
    the switches (recuperation, regeneration, bus) kept. The drive then also ignores the
    actuators' friction and leakage."""
    ideal = Stage()
    return replace(
        circuit,
        ideal=True,
        pump=ideal,
        motor=ideal,
        supply=ideal,
        charge=ideal,
        pump_efficiency=1.0,
        valve_leakage=0.0,
        charge_pressure=None,
        motors=tuple(_ideal_motor(m) for m in circuit.motors),
    )


def drive_model(circuit: Circuit) -> Drive:
    """The drive model of an actuators TOML's ``[circuit]`` table (by its ``kind``; the
    paper's circuit: :class:`ConstantPressure`); ``ideal = true``: :func:`ideal_circuit`."""
    return _DRIVES[circuit.kind].from_circuit(ideal_circuit(circuit) if circuit.ideal else circuit)


def drive_of(arm: Arm) -> Drive:
    """The drive model of ``arm`` (of its ``[circuit]`` table)."""
    return drive_model(arm.circuit)


def with_drive(arm: Arm, kind: str, overrides: dict | Circuit | None = None) -> Arm:
    """``arm`` driven by the drive ``kind`` (one of :data:`DRIVE_KINDS`).

    ``overrides``: ``[circuit]`` keys with TOML values (e.g. ``{"margin": 1e6}``), validated as
    in a file, applied to the arm's circuit; or a whole :class:`Circuit` (e.g. another TOML's)
    used instead of it. Either way its ``kind`` becomes ``kind``, and an ideal arm stays ideal.

    Raises:
        ConfigError: An unknown kind, key or a bad value (one line, naming it).
    """
    if isinstance(overrides, Circuit):
        base, table = overrides, {}
    else:
        base, table = arm.circuit, dict(overrides or {})
    circuit = circuit_with(base, {**table, "kind": kind}, f"drive {kind!r}")
    return replace(arm, circuit=replace(circuit, ideal=circuit.ideal or arm.circuit.ideal))
