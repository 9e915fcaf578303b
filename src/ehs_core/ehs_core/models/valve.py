"""Valve-controlled electro-hydraulic servo system with a hydraulic rotary actuator.

Thesis Ch. 2.1.1, equations (2.1)-(2.6); parameters of Tables 3-1/4-1 (Ch. 3-4)
and 5-1/5-2 (Ch. 5, with Coulomb/Stribeck friction and polynomial leakage).

State (thesis coordinates, integrated directly by the simulator so that the
"true" plant and the nominal model share one set of equations):

    x1 = theta [rad], x2 = theta_dot [rad/s], x3 = D_m P_L / J [rad/s^2]

    x1' = x2
    x2' = x3 + f1(x2) + d1(t)                         (2.6)
    x3' = f2(x2, x3) + g2(x3, u) u + d2(t)

The simulator uses these functions with the "true" parameter set; observers and
controllers use them with the nominal set.  Interpretations of the thesis text are
listed in docs/interpretations.md (V-1 ... V-6).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from typing import Callable

from ..interfaces import PlantModel
from ..params import ParamSet, pfield

INPUT_KIND = "valve_voltage"
VALVE_LIMIT = 10.0      # V: the servo valve's input range (3.36)


@dataclass(frozen=True)
class ValveParams(ParamSet):
    """Parameters of (2.1)-(2.6).  Defaults are none: every set names all values."""
    J: float = pfield(doc="inertia of the actuator and load", unit="kg m^2", lo=0.0, lo_open=True)
    B: float = pfield(doc="viscous friction coefficient", unit="N m s/rad", lo=0.0)
    D_m: float = pfield(doc="radian displacement of the rotary actuator", unit="m^3/rad", lo=0.0, lo_open=True)
    beta_e: float = pfield(doc="effective bulk modulus", unit="Pa", lo=0.0, lo_open=True)
    C_t: float = pfield(doc="internal leakage coefficient (C_1 in Table 5-1)", unit="m^3/(s Pa)", lo=0.0)
    k_t: float = pfield(doc="total load flow coefficient (2.5)", unit="m^3/(s V Pa^0.5)", lo=0.0, lo_open=True)
    P_s: float = pfield(doc="supply pressure", unit="Pa", lo=0.0, lo_open=True)
    V_t: float = pfield(doc="total control volume", unit="m^3", lo=0.0, lo_open=True)
    # Ch. 5 extensions (Table 5-1).  Zero reproduces the Ch. 3-4 model exactly.
    tau_c: float = pfield(0.0, doc="Coulomb friction torque (tau_c0, Table 5-1)", unit="N m", lo=0.0)
    tau_s: float = pfield(0.0, doc="Stribeck (static excess) torque (tau_s0, Table 5-1)", unit="N m", lo=0.0)
    omega_s: float = pfield(0.01, doc="Stribeck velocity (omega_s, Table 5-1)", unit="rad/s", lo=0.0, lo_open=True)
    c_f: float = pfield(100.0, doc="slope of the tanh friction sign; not given in the thesis (interpretation V-3)",
                        unit="s/rad", lo=0.0, lo_open=True)
    C_0: float = pfield(0.0, doc="quadratic leakage coefficient (C_0, Table 5-1)", unit="m^3/(s Pa^2)", lo=0.0)
    C_2: float = pfield(0.0, doc="constant leakage magnitude (C_2, Table 5-1)", unit="m^3/s", lo=0.0)


class ValveModel(PlantModel):
    """(2.6) for one parameter set.

    f1, f2 and g2 are built once per parameter set as closures over precomputed
    coefficients: they are evaluated 80 times per 1 ms sample (RK4, 20 sub-steps),
    and a closure call costs a third of a bound-method chain.  Each is still
    defined exactly once, here.
    """

    Params = ValveParams
    kind = "valve"
    input_kind = INPUT_KIND
    state_names = ("x1", "x2", "x3")
    # built per parameter set in __init__ (closures, see above)
    derivatives: Callable
    friction_torque: Callable
    f1: Callable
    df1: Callable
    leakage_flow: Callable
    f2: Callable
    g2: Callable

    def __init__(self, params: ValveParams):
        super().__init__(params)
        p = params
        exp, tanh, sqrt = math.exp, math.tanh, math.sqrt
        J, B = p.J, p.B
        tau_c, tau_s, inv_ws, c_f = p.tau_c, p.tau_s, 1.0 / p.omega_s, p.c_f
        k_x2 = 4.0 * p.D_m ** 2 * p.beta_e / (p.J * p.V_t)      # 4 D_m^2 beta_e / (J V_t)
        k_q = 4.0 * p.beta_e * p.D_m / (p.J * p.V_t)             # maps a flow [m^3/s] to x3' units
        k_ct = 4.0 * p.beta_e * p.C_t / p.V_t                    # 4 beta_e C_t / V_t
        k_g = 4.0 * p.D_m * p.beta_e * p.k_t / (p.J * p.V_t)     # g2 coefficient
        C_t, C_0, C_2, P_s = p.C_t, p.C_0, p.C_2, p.P_s
        self._j_over_dm = j_over_dm = p.J / p.D_m
        friction = (tau_c > 0.0) or (tau_s > 0.0)
        polyleak = (C_0 > 0.0) or (C_2 > 0.0)

        # --- (2.1): friction torque -------------------------------------------
        def friction_torque(x2: float) -> float:
            """tau_f(x2) = B x2 + (tau_c + tau_s exp(-|x2|/omega_s)) tanh(c_f x2)  [N m].

            Ch. 3-4 use tau_f = B x2 (2.1); Ch. 5 adds the Coulomb/Stribeck term of
            Table 5-1 / (5.47) (interpretation V-2: the exponent is negative).
            """
            if friction:
                return B * x2 + (tau_c + tau_s * exp(-abs(x2) * inv_ws)) * tanh(c_f * x2)
            return B * x2

        def f1(x2: float) -> float:
            """f1(x2) = -tau_f / J  (2.6)."""
            return -friction_torque(x2) / J

        def df1(x2: float) -> float:
            """d f1 / d x2 (for the analytic derivative of backstepping's virtual control)."""
            if not friction:
                return -B / J
            ex = exp(-abs(x2) * inv_ws)
            th = tanh(c_f * x2)
            sgn = 1.0 if x2 > 0.0 else (-1.0 if x2 < 0.0 else 0.0)
            dtf = B + tau_s * ex * (-sgn * inv_ws) * th + (tau_c + tau_s * ex) * c_f * (1.0 - th * th)
            return -dtf / J

        # --- (2.2): leakage and pressure dynamics ------------------------------
        def leakage_flow(PL: float) -> float:
            """Q_i(P_L) = C_t P_L (2.2), plus C_0 P_L|P_L| + C_2 sign(P_L) of Table 5-1 (V-4)."""
            q = C_t * PL
            if polyleak:
                q += C_0 * PL * abs(PL) + C_2 * (1.0 if PL > 0.0 else (-1.0 if PL < 0.0 else 0.0))
            return q

        def f2(x2: float, x3: float) -> float:
            """f2(x2, x3) = -(4 D_m^2 beta_e / (J V_t)) x2 - (4 beta_e C_t / V_t) x3  (2.6)."""
            if polyleak:
                return -k_x2 * x2 - k_q * leakage_flow(j_over_dm * x3)
            return -k_x2 * x2 - k_ct * x3

        def g2(x3: float, u: float) -> float:
            """g2(x3, u) = (4 D_m beta_e k_t/(J V_t)) sqrt(P_s - sign(u) (J/D_m) x3)  (2.5)-(2.6).

            sign(0) = 0.  The root's argument is clipped at 0 (|P_L| > P_s is outside
            Assumption 2-1; interpretation V-5).
            """
            arg = P_s - (1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)) * j_over_dm * x3
            return k_g * sqrt(arg) if arg > 0.0 else 0.0

        def derivatives(t: float, x, u: float, d1: float = 0.0, d2: float = 0.0, tau: float = 0.0):
            """(2.6) with injected lumped disturbances d1 [rad/s^2], d2 [rad/s^3] and an external
            torque tau [N m] opposing positive rotation, which enters (2.1) as -tau/J (V-8)."""
            x2 = x[1]
            x3 = x[2]
            if tau:
                d1 = d1 - tau / J
            return (x2, x3 + f1(x2) + d1, f2(x2, x3) + g2(x3, u) * u + d2)

        self.friction_torque = friction_torque
        self.f1 = f1
        self.df1 = df1
        self.leakage_flow = leakage_flow
        self.f2 = f2
        self.g2 = g2
        self.derivatives = derivatives

    @property
    def default_input_limit(self) -> float:
        """+/-10 V of the servo valve (3.36)."""
        return VALVE_LIMIT

    # --- common interface used by observers / controllers ------------------------
    def f_mech(self, x1: float, x2: float) -> float:
        return self.f1(x2)

    def df_mech(self, x1: float, x2: float) -> float:
        return self.df1(x2)

    def f_press(self, x1: float, x2: float, x3: float) -> float:
        return self.f2(x2, x3)

    def g_in(self, x1: float, x3: float, u: float) -> float:
        return self.g2(x3, u)

    def x3_from_pressures(self, p1: float, p2: float) -> float:
        """x3 = D_m (P1 - P2) / J."""
        return (p1 - p2) / self._j_over_dm

    def outputs(self, x):
        """Angle and chamber pressures: P1 = (P_s + P_L)/2, P2 = (P_s - P_L)/2 (V-6)."""
        PL = self._j_over_dm * x[2]
        ps = self.params.P_s
        return x[0], 0.5 * (ps + PL), 0.5 * (ps - PL)

    def thesis_state(self, x):
        return x[0], x[1], x[2]

    def load_pressure_rate(self, x, xdot) -> float:
        """d(P1 - P2)/dt = (J/D_m) x3'."""
        return self._j_over_dm * xdot[2]

    def initial_state(self, angle: float, p_mean: float = 2.0e6):
        """At rest at ``angle`` with no load pressure (the mean pressure is P_s/2 by (2.3); V-6)."""
        return (angle, 0.0, 0.0)


def derivatives(t: float, x, u: float, params: ValveParams):
    """Module-level form ``derivatives(t, x, u, params)`` of (2.6), undisturbed."""
    return ValveModel(params).derivatives(t, x, u)
