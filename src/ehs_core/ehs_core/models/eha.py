"""Pump-controlled electro-hydrostatic actuator (VSPHS / EHA).

Thesis Ch. 2.1.2, equations (2.9)-(2.16); nominal parameters of Table 6-1 / 7-1.

Physical state integrated by the simulator (SI units):

    (phi [rad], phi_dot [rad/s], P1 [Pa], P2 [Pa], omega_m [rad/s])

    J phi''  = D_A (P1 - P2) - B phi' - A_f S_f(phi') - tau_l                (2.9)
    P1'      = beta_e/(V01 + D_A phi) (D_p w - C_t (P1-P2) + Q_v5 - Q_v3 - D_A phi')   (2.10)-(2.12)
    P2'      = beta_e/(V02 - D_A phi) (-D_p w + C_t (P1-P2) + Q_v6 - Q_v4 + D_A phi')

with anti-cavitation check valves V5/V6 and relief valves V3/V4 kept (the thesis
drops the relief flows under (2.13); the simulator keeps them so a relief setting
can be tested).  ``omega_m`` is the pump speed; it follows the command through an
optional first-order lag (motor_tc > 0) or equals it (motor_tc = 0).

The reduced model (2.15)-(2.16) in thesis coordinates
x = (phi, phi_dot, D_A/J_A (P1-P2)) is what observers and controllers use:

    x2' = x3 + f2(x2) + d1
    x3' = g3(x1) u + f3(x1, x2, x3) + d2

Interpretations are listed in docs/interpretations.md (E-1 ... E-6).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..integrators import solve_tanh
from ..interfaces import PlantModel
from ..params import ConfigError, ParamSet, pfield

INPUT_KIND = "pump_speed"
GRAVITY = 9.80665


@dataclass(frozen=True)
class EHAParams(ParamSet):
    """Parameters of (2.9)-(2.16).  The first nine are Table 6-1 / 7-1."""
    B: float = pfield(doc="viscous friction coefficient B_f", unit="N m s/rad", lo=0.0)
    A_f: float = pfield(doc="Coulomb friction coefficient A_f", unit="N m", lo=0.0)
    J_A: float = pfield(doc="moment of inertia of the actuator", unit="kg m^2", lo=0.0, lo_open=True)
    D_A: float = pfield(doc="actuator displacement", unit="m^3/rad", lo=0.0, lo_open=True)
    D_P: float = pfield(doc="pump displacement", unit="m^3/rad", lo=0.0, lo_open=True)
    beta_e: float = pfield(doc="effective bulk modulus", unit="Pa", lo=0.0, lo_open=True)
    C_t: float = pfield(doc="total leakage coefficient C_At + C_Pt", unit="m^3/(s Pa)", lo=0.0)
    V01: float = pfield(doc="initial volume of the forward chamber incl. pipe", unit="m^3", lo=0.0, lo_open=True)
    V02: float = pfield(doc="initial volume of the reverse chamber incl. pipe", unit="m^3", lo=0.0, lo_open=True)
    # S_f(x2) = tanh(tau1 x2) - tanh(tau2 x2), Ch. 6.3.1.
    tau1: float = pfield(100.0, doc="first tanh slope of the smooth friction S_f (6.3.1)", unit="s/rad", lo=0.0)
    tau2: float = pfield(5.0, doc="second tanh slope of the smooth friction S_f (6.3.1)", unit="s/rad", lo=0.0)
    # Gravitational load on a drum (Fig. 7-2).  Not in Table 6-1: bench values (E-3).
    m_load: float = pfield(0.0, doc="gravitational load mass hanging from the drum", unit="kg", lo=0.0)
    r_drum: float = pfield(0.05, doc="drum radius (not given in the thesis; E-3)", unit="m", lo=0.0, lo_open=True)
    load_sign: float = pfield(1.0, doc="+1: the load opposes positive rotation (lifting); -1: aids it",
                              choices=(1.0, -1.0))
    # Valves V3-V6 (E-4): linear flow gains beyond the cracking pressure.
    P_tank: float = pfield(0.0, doc="tank (suction) pressure, gauge", unit="Pa")
    P_relief: float = pfield(1.0e7, doc="relief valve V3/V4 setting, gauge", unit="Pa", lo=0.0, lo_open=True)
    K_relief: float = pfield(1.0e-11, doc="relief valve flow gain above the setting", unit="m^3/(s Pa)", lo=0.0)
    K_check: float = pfield(1.0e-11, doc="anti-cavitation check valve V5/V6 flow gain", unit="m^3/(s Pa)", lo=0.0)
    # Pilot-operated check valves V1/V2 (Remark 2-2; E-9).
    po_lock_speed: float = pfield(0.0, doc="pilot-operated check valves V1/V2 (Remark 2-2): below this pump speed "
                                  "both are closed and the chambers are sealed from the pump; 0 = always open, the "
                                  "model (2.13) of the thesis", unit="rad/s", lo=0.0)
    C_At_frac: float = pfield(0.5, doc="share of C_t that is the actuator's own cross-port leakage, which closed "
                              "V1/V2 do not stop (the rest is the pump's)", lo=0.0, hi=1.0)
    # DC motor + MD03 (E-5).
    omega_max: float = pfield(314.0, doc="pump speed limit", unit="rad/s", lo=0.0, lo_open=True)
    motor_tc: float = pfield(0.0, doc="first-order lag of pump speed to command; 0 = none", unit="s", lo=0.0)
    motor_accel_max: float = pfield(0.0, doc="pump acceleration ramp limit; 0 = none", unit="rad/s^2", lo=0.0)
    V_min_frac: float = pfield(0.05, doc="chamber volume floor as a fraction of V0 (numerical guard)",
                               lo=0.0, lo_open=True, hi=1.0)

    def validate(self):
        if self.tau1 < self.tau2:
            raise ConfigError("tau1", f"must be >= tau2 ({self.tau2}) so that S_f has the friction sign")


class EHAModel(PlantModel):
    """(2.9)-(2.16) for one parameter set."""

    Params = EHAParams
    kind = "eha"
    input_kind = INPUT_KIND
    state_names = ("phi", "phi_dot", "P1", "P2", "omega_m")
    # f2, f3, g3 of (2.16) and the stroke; omega_max is the default output limit.  The load, the
    # valves, the motor lag and the tank act in the physical plant only.
    nominal_params = ("B", "A_f", "J_A", "D_A", "D_P", "beta_e", "C_t", "V01", "V02", "tau1", "tau2", "omega_max",
                      "V_min_frac")
    limit_params = ("omega_max",)

    def __init__(self, params: EHAParams):
        super().__init__(params)
        p = params
        self.J_total = p.J_A + p.m_load * p.r_drum ** 2           # drum load inertia adds to J_A
        self.tau_gravity = p.load_sign * p.m_load * GRAVITY * p.r_drum
        self._da_over_j = p.D_A / p.J_A
        self._da2_over_j = p.D_A ** 2 / p.J_A
        self._dadp_over_j = p.D_A * p.D_P / p.J_A

    # --- friction ----------------------------------------------------------------
    def S_f(self, x2: float) -> float:
        """S_f(x2) = tanh(tau1 x2) - tanh(tau2 x2)  (6.3.1)."""
        p = self.params
        return math.tanh(p.tau1 * x2) - math.tanh(p.tau2 * x2)

    # --- reduced model (2.15)-(2.16), thesis coordinates ---------------------------
    def f2(self, x2: float) -> float:
        """f2(x2) = -(B/J_A) x2 - A_f S_f(x2) / J_A  (2.16)."""
        p = self.params
        return -(p.B * x2 + p.A_f * self.S_f(x2)) / p.J_A

    def _stiffness(self, x1: float) -> float:
        """beta_e/(V01 + D_A x1) + beta_e/(V02 - D_A x1), with the volume floor."""
        p = self.params
        v1 = max(p.V01 + p.D_A * x1, p.V_min_frac * p.V01)
        v2 = max(p.V02 - p.D_A * x1, p.V_min_frac * p.V02)
        return p.beta_e / v1 + p.beta_e / v2

    def f3(self, x1: float, x2: float, x3: float) -> float:
        """f3 = -(beta/(V01 + D_A x1) + beta/(V02 - D_A x1)) (C_t x3 + D_A^2/J_A x2)  (2.16)."""
        return -self._stiffness(x1) * (self.params.C_t * x3 + self._da2_over_j * x2)

    def g3(self, x1: float) -> float:
        """g3 = (beta/(V01 + D_A x1) + beta/(V02 - D_A x1)) D_A D_P / J_A  (2.16)."""
        return self._stiffness(x1) * self._dadp_over_j

    def df2(self, x2: float) -> float:
        """d f2 / d x2."""
        p = self.params
        t1, t2 = math.tanh(p.tau1 * x2), math.tanh(p.tau2 * x2)
        return -(p.B + p.A_f * (p.tau1 * (1 - t1 * t1) - p.tau2 * (1 - t2 * t2))) / p.J_A

    @property
    def default_input_limit(self) -> float:
        """The pump speed limit omega_max."""
        return self.params.omega_max

    @property
    def angle_range(self) -> tuple:
        """The stroke: where a chamber volume V01 + D_A phi or V02 - D_A phi reaches zero."""
        p = self.params
        return (-p.V01 / p.D_A, p.V02 / p.D_A)

    # --- common interface used by observers / controllers ------------------------
    def f_mech(self, x1: float, x2: float) -> float:
        return self.f2(x2)

    def df_mech(self, x1: float, x2: float) -> float:
        return self.df2(x2)

    def f_press(self, x1: float, x2: float, x3: float) -> float:
        return self.f3(x1, x2, x3)

    def g_in(self, x1: float, x3: float, u: float) -> float:
        return self.g3(x1)

    def f_mech_stiff(self, x1: float, x2: float) -> float:
        """-A_f tanh(tau1 x2) / J_A: the steep half of S_f (slope A_f tau1 / J_A, 3e4 1/s on the bench set,
        far beyond an explicit step at 1 ms: docs/sampled.md).  The tanh(tau2 x2) half and B stay explicit."""
        p = self.params
        return -p.A_f * math.tanh(p.tau1 * x2) / p.J_A

    def solve_mech_implicit(self, x1: float, b: float, h: float) -> float:
        p = self.params
        return solve_tanh(b, h * p.A_f / p.J_A, p.tau1)

    def x3_from_pressures(self, p1: float, p2: float) -> float:
        """x3 = D_A (P1 - P2) / J_A  (2.15)."""
        return self._da_over_j * (p1 - p2)

    # --- the physical plant ---------------------------------------------------------
    def valve_flows(self, P1: float, P2: float):
        """(Q_v3, Q_v4, Q_v5, Q_v6): relief flows out of, check-valve flows into, each chamber."""
        p = self.params
        q3 = p.K_relief * (P1 - p.P_relief) if P1 > p.P_relief else 0.0
        q4 = p.K_relief * (P2 - p.P_relief) if P2 > p.P_relief else 0.0
        q5 = p.K_check * (p.P_tank - P1) if P1 < p.P_tank else 0.0
        q6 = p.K_check * (p.P_tank - P2) if P2 < p.P_tank else 0.0
        return q3, q4, q5, q6

    def pressure_rates(self, phi: float, phi_dot: float, P1: float, P2: float, w: float):
        """(2.10)-(2.12) with valve flows: (P1', P2')."""
        p = self.params
        q3, q4, q5, q6 = self.valve_flows(P1, P2)
        v1 = max(p.V01 + p.D_A * phi, p.V_min_frac * p.V01)
        v2 = max(p.V02 - p.D_A * phi, p.V_min_frac * p.V02)
        if p.po_lock_speed > 0.0 and abs(w) < p.po_lock_speed:
            # V1/V2 closed (Remark 2-2): no pump flow, and only the actuator's own leakage remains
            leak = p.C_t * p.C_At_frac * (P1 - P2)
            qp = 0.0
        else:
            leak = p.C_t * (P1 - P2)
            qp = p.D_P * w
        dP1 = p.beta_e / v1 * (qp - leak + q5 - q3 - p.D_A * phi_dot)
        dP2 = p.beta_e / v2 * (-qp + leak + q6 - q4 + p.D_A * phi_dot)
        return dP1, dP2

    def motor_rate(self, omega_m: float, u: float) -> float:
        p = self.params
        if p.motor_tc <= 0.0:
            return 0.0
        a = (u - omega_m) / p.motor_tc
        if p.motor_accel_max > 0.0:
            a = max(-p.motor_accel_max, min(p.motor_accel_max, a))
        return a

    def derivatives(self, t: float, x, u: float, d1: float = 0.0, d2: float = 0.0, tau: float = 0.0):
        """Physical ODE.  ``u`` is the commanded pump speed [rad/s].

        ``d1`` [rad/s^2] and ``d2`` [rad/s^3] are injected in thesis units (E-6):
        d1 adds to phi'', d2 to x3' split equally over P1' and -P2'.
        ``tau`` is an external torque [N m] opposing positive rotation.
        """
        p = self.params
        phi, phi_dot, P1, P2, omega_m = x
        w = u if p.motor_tc <= 0.0 else omega_m
        torque = p.D_A * (P1 - P2) - p.B * phi_dot - p.A_f * self.S_f(phi_dot) - self.tau_gravity - tau
        acc = torque / self.J_total + d1
        dP1, dP2 = self.pressure_rates(phi, phi_dot, P1, P2, w)
        if d2 != 0.0:
            half = 0.5 * d2 / self._da_over_j
            dP1 += half
            dP2 -= half
        return (phi_dot, acc, dP1, dP2, self.motor_rate(omega_m, u))

    def outputs(self, x):
        return x[0], x[2], x[3]

    def thesis_state(self, x):
        return x[0], x[1], self._da_over_j * (x[2] - x[3])

    def load_pressure_rate(self, x, xdot) -> float:
        """d(P1 - P2)/dt."""
        return xdot[2] - xdot[3]

    def initial_state(self, angle: float, p_mean: float = 2.0e6):
        """At rest, holding the gravity torque: D_A (P1 - P2) = tau_gravity."""
        dp = self.tau_gravity / self.params.D_A
        return (angle, 0.0, p_mean + 0.5 * dp, p_mean - 0.5 * dp, 0.0)


def derivatives(t: float, x, u: float, params: EHAParams):
    """Module-level form ``derivatives(t, x, u, params)`` of (2.9)-(2.14), undisturbed."""
    return EHAModel(params).derivatives(t, x, u)
