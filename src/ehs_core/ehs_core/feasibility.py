"""Can an EHA parameter set produce a trajectory at all?  (issue 4: "the parameters come first")

For a reference x1d(t) the inverse of (2.9)-(2.14) in steady flow gives, at every t:

    torque   tau  = J_total x1d'' + B x1d' + A_f S_f(x1d') + tau_gravity       (2.9)
    pressure dP   = tau / D_A                                                  P1 - P2
    flow     Q    = D_A x1d' + C_t dP + (V_eff / beta_e) dP'                  (2.10)-(2.12)
    pump     w    = Q / D_P                                                    u = omega_p

with V_eff = V01 V02 / (V01 + V02) (the two chambers' compressibility in series, at
mid stroke).  The check compares max |w| with the pump speed limit and the peak
chamber pressure (mean + |dP|/2) with the relief setting.  No controller is
involved: if this fails, no controller can track the trajectory on that rig.
"""
from __future__ import annotations

from dataclasses import dataclass

from .models.eha import EHAModel, EHAParams
from .trajectories import TrajectoryParams, make_trajectory


@dataclass(frozen=True)
class Feasibility:
    trajectory: str
    m_load: float
    max_speed: float          # max |x1d'| [rad/s]
    max_dp: float             # max |P1 - P2| needed [Pa]
    max_pump_speed: float     # max |omega_p| needed [rad/s]
    leakage_share: float      # share of the pump flow at the peak that is leakage C_t dP
    pump_ok: bool
    pressure_ok: bool

    @property
    def ok(self) -> bool:
        return self.pump_ok and self.pressure_ok


def check(params: EHAParams, trajectory: str, m_load: float, duration: float = 20.0, dt: float = 1e-3,
          p_mean: float = 2.0e6) -> Feasibility:
    from dataclasses import replace
    p = replace(params, m_load=m_load)
    model = EHAModel(p)
    ref = make_trajectory(TrajectoryParams(type=trajectory))
    v_eff = p.V01 * p.V02 / (p.V01 + p.V02)
    n = int(round(duration / dt))
    max_v = max_dp = max_w = 0.0
    share_at_peak = 0.0
    prev_dp = None
    for k in range(n + 1):
        r = ref(k * dt)
        tau = model.J_total * r.r_dd + p.B * r.r_d + p.A_f * model.S_f(r.r_d) + model.tau_gravity
        dp = tau / p.D_A
        ddp = 0.0 if prev_dp is None else (dp - prev_dp) / dt
        prev_dp = dp
        q = p.D_A * r.r_d + p.C_t * dp + v_eff / p.beta_e * ddp
        w = q / p.D_P
        max_v = max(max_v, abs(r.r_d))
        max_dp = max(max_dp, abs(dp))
        if abs(w) > max_w:
            max_w = abs(w)
            share_at_peak = abs(p.C_t * dp) / max(abs(q), 1e-30)
    return Feasibility(trajectory, m_load, max_v, max_dp, max_w, share_at_peak,
                       pump_ok=max_w <= p.omega_max, pressure_ok=p_mean + 0.5 * max_dp <= p.P_relief)


# The experiments of Ch. 6.3.2 and 7.3.2: (trajectory preset, load [kg]).
EXPERIMENTS = (("ch6_slow", 1.0), ("ch6_slow", 21.0), ("ch6_fast", 1.0), ("ch7_case1", 10.0), ("ch7_case2", 15.0))


