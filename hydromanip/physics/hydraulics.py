"""Valve-controlled cylinders, quasistatic (DESIGN.md "Hydraulics"): chamber pressures, flows,
powers, the Bernoulli term and the linear and nonlinear power maps K_L and K (eqs. 8-19)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydromanip._chunks import chunks
from hydromanip.model.arm import Arm

#: Relative slack on the pressure bounds, for round-off only [-].
PRESSURE_RTOL = 1e-9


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


def chamber_pressures(F, direction, cap_area, annulus_area, p_s: float, p_t: float):
    """Chamber pressures pA (cap side), pB (rod side) [Pa] of a symmetric 4-way valve with
    matched orifices that delivers force ``F`` [N] (DESIGN.md "Hydraulics").

    Extension: (p_s - pA) = r^2 (pB - p_t); retraction: (p_s - pB) = (pA - p_t) / r^2, with
    r = A_A / A_B and F = pA A_A - pB A_B in both cases.
    """
    A_A, A_B = cap_area, annulus_area
    r2 = (A_A / A_B) ** 2
    pB_ext = (A_A * p_s + A_A * r2 * p_t - F) / (A_A * r2 + A_B)
    pA_ext = p_s - r2 * (pB_ext - p_t)
    pA_ret = (F + A_B * p_s + A_B * p_t / r2) / (A_A + A_B / r2)
    pB_ret = p_s - (pA_ret - p_t) / r2
    ext = direction > 0
    return np.where(ext, pA_ext, pA_ret), np.where(ext, pB_ext, pB_ret)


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
        P_pump: Pump power p_s Q [W] (constant-pressure supply).
        pressure_ok: p_t <= pA, pB <= p_s (else saturation or cavitation).
        cap_area, annulus_area: A_A and A_B of each actuator [m^2], shape (n,).
        bernoulli_cap, bernoulli_rod: K_b of each actuator's cap and rod side [Pa s^2/m^2]
            (eqs. 8-11), shape (n,).

    The inlet quantities, selections by the direction, are computed when asked for (stored,
    they would add 9 doubles per sample to write): ``A_in``, ``p_in`` and ``K_b``.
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
        """Pump minus mechanical power [W]; >= 0 wherever the pressures are feasible."""
        return self.P_pump - self.P_mech


#: Samples per chunk: the temporaries of one chunk stay in cache.
CHUNK = 16384
_FIELDS = ("pA", "pB", "Q", "P_mech", "P_hyd", "P_pump")


def hydraulics(arm: Arm, F: np.ndarray, v: np.ndarray, chunk: int = CHUNK) -> Hydraulics:
    """Pressures, flows and powers of every actuator for forces ``F`` [N] and rod velocities
    ``v`` [m/s], each of shape (N, n).

    Evaluated per actuator and chunk of samples with the per-actuator constants of
    :func:`chamber_pressures` folded, in the same order of operations: the results are those
    of the whole-array formulas bit for bit. The arrays returned are (N, n) views of (n, N)
    buffers.
    """
    c = arm.circuit
    p_s, p_t = c.supply_pressure, c.tank_pressure
    F, v = np.asarray(F, float), np.asarray(v, float)
    direction = motion_direction(v)
    N, n = F.shape
    out = {name: np.empty((n, N)) for name in _FIELDS}
    ok = np.empty((n, N), dtype=bool)
    A_A, A_B = np.asarray(arm.cap_area, float), np.asarray(arm.annulus_area, float)
    # the constant sub-expressions of chamber_pressures, evaluated as it does (per actuator)
    r2 = (A_A / A_B) ** 2
    c_ext = A_A * p_s + A_A * r2 * p_t
    d_ext = A_A * r2 + A_B
    c_ret1, c_ret2 = A_B * p_s, A_B * p_t / r2
    d_ret = A_A + A_B / r2
    kb_cap, kb_rod = arm.bernoulli
    slack = PRESSURE_RTOL * p_s
    lo_ok, hi_ok = p_t - slack, p_s + slack
    for sl in chunks(N, chunk):
        for i in range(n):
            f, vi = F[sl, i], v[sl, i]
            ext = direction[sl, i] > 0
            pB_ext = (c_ext[i] - f) / d_ext[i]
            pA_ext = p_s - r2[i] * (pB_ext - p_t)
            pA_ret = (f + c_ret1[i] + c_ret2[i]) / d_ret[i]
            pB_ret = p_s - (pA_ret - p_t) / r2[i]
            pA = np.where(ext, pA_ext, pA_ret)
            pB = np.where(ext, pB_ext, pB_ret)
            o = {name: out[name][i, sl] for name in _FIELDS}  # the products go straight there
            o["pA"][:], o["pB"][:] = pA, pB
            Q = np.multiply(np.where(ext, A_A[i], A_B[i]), np.abs(vi), out=o["Q"])
            np.multiply(f, vi, out=o["P_mech"])
            np.multiply(np.where(ext, pA, pB), Q, out=o["P_hyd"])
            np.multiply(p_s, Q, out=o["P_pump"])
            np.logical_and(np.minimum(pA, pB) >= lo_ok, np.maximum(pA, pB) <= hi_ok, out=ok[i, sl])
    return Hydraulics(
        direction=direction,
        pressure_ok=ok.T,
        cap_area=A_A,
        annulus_area=A_B,
        bernoulli_cap=np.asarray(kb_cap, float),
        bernoulli_rod=np.asarray(kb_rod, float),
        **{name: arr.T for name, arr in out.items()},
    )


def power_pressure(arm: Arm, hyd: Hydraulics, variant: str = "supply") -> np.ndarray:
    """P_p of eqs. 12-19 [Pa], shape (N, n): the supply pressure (default; then K_L dq is the
    signed pump power per actuator) or the computed inlet chamber pressure ("chamber")."""
    if variant == "supply":  # a read-only broadcast of the constant: no memory per sample
        return np.broadcast_to(np.float64(arm.circuit.supply_pressure), hyd.pA.shape)
    if variant == "chamber":
        return hyd.p_in
    from hydromanip.errors import ConfigError

    raise ConfigError(f"power pressure {variant!r} is not one of: supply, chamber")


def power_maps(D: np.ndarray, hyd: Hydraulics, P_p: np.ndarray, v: np.ndarray):
    """The linear and nonlinear power maps (eqs. 16-19, with the piston area kept):

    K_L = diag(P_p A_in) D and K = diag(A_in (P_p + K_b v^2)) D, shapes (N, n, n) [W s/rad].
    For the paper's arm D = diag(dL_i/dq_i), which gives DESIGN.md's diagonal forms.
    Evaluated per entry (the same products as the broadcast formulas); the arrays returned are
    (N, n, n) views of (n, n, N) buffers, filled chunk by chunk (the temporaries stay in cache).
    """
    N, n, m = D.shape
    K_L, K = np.empty((n, m, N)), np.empty((n, m, N))
    # an all-zero entry of D (the paper's arm: off the diagonal) gives zeros, written once
    # here; every entry is written once (a zero-filled buffer is written twice when reused)
    cols = [[j for j in range(m) if i == j or np.any(D[:, i, j])] for i in range(n)]
    for i in range(n):
        for j in set(range(m)) - set(cols[i]):
            K_L[i, j] = K[i, j] = 0.0
    for sl in chunks(N, CHUNK):
        for i in range(n):
            ext = hyd.direction[sl, i] > 0
            A_in = np.where(ext, hyd.cap_area[i], hyd.annulus_area[i])
            K_b = np.where(ext, hyd.bernoulli_cap[i], hyd.bernoulli_rod[i])
            lin = P_p[sl, i] * A_in
            nonlin = A_in * (P_p[sl, i] + K_b * v[sl, i] ** 2)
            for j in cols[i]:
                np.multiply(lin, D[sl, i, j], out=K_L[i, j, sl])
                np.multiply(nonlin, D[sl, i, j], out=K[i, j, sl])
    return K_L.transpose(2, 0, 1), K.transpose(2, 0, 1)


def bernoulli_ratio(hyd: Hydraulics, P_p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """K_b v^2 / P_p [-]: how far the nonlinear power map is from the linear one."""
    return hyd.K_b * v**2 / P_p
