"""Can an EHA parameter set produce the thesis's experiments at all?

    ./ehs feasibility [--param-set table_6_1] [--json]

For each experiment of Ch. 6.3.2 / 7.3.2 (trajectory, load) it prints the speed,
pressure difference and pump speed that the reference needs by inverting
(2.9)-(2.14) (no controller involved) and whether the pump speed limit and the
relief setting allow them.  See docs/eha_parameters.md.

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

import argparse
import dataclasses
import json
import math
import sys
from dataclasses import dataclass

from ehs_core.files import load_param_set
from ehs_core.models.eha import EHAModel, EHAParams
from ehs_core.params import ConfigError
from ehs_core.trajectories import TrajectoryParams, make_trajectory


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ehs feasibility", description=__doc__.split("\n\n")[0])
    ap.add_argument("--param-set", default="table_6_1", help="named EHA parameter set (config/plants)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        p = load_param_set(a.param_set, "eha")
    except ConfigError as e:
        print(f"ehs feasibility: {e}", file=sys.stderr)
        return 2
    rows = [check(p, tr, m) for tr, m in EXPERIMENTS]
    if a.json:
        print(json.dumps({"param_set": a.param_set, "omega_max": p.omega_max, "P_relief": p.P_relief,
                          "experiments": [dict(dataclasses.asdict(r), ok=r.ok) for r in rows]}, indent=2))
        return 0
    print(f"{a.param_set}: pump limit {p.omega_max:.0f} rad/s, relief {p.P_relief / 1e6:.1f} MPa")
    print(f"{'experiment':<12s}{'load':>6s}{'max v':>10s}{'max dP':>10s}{'pump':>11s}{'rpm':>8s}{'leak':>7s}  ok")
    for r in rows:
        print(f"{r.trajectory:<12s}{r.m_load:5.0f}kg{r.max_speed:9.3f} {r.max_dp / 1e6:8.2f}MPa{r.max_pump_speed:8.0f}r/s"
              f"{r.max_pump_speed * 60 / (2 * math.pi):8.0f}{r.leakage_share:7.2f}  {'yes' if r.ok else 'NO'}")
    return 0 if all(r.ok for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
