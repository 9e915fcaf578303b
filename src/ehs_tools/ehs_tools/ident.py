"""Identification of the EHA (2.9)-(2.14) from recorded angle, pressures and command (issue 19).

The numerics behind ``./ehs identify`` (ehs_tools.identify is the command and its report); the
method is docs/identification.md's:

1. **Equation error** (linear least squares) where the model is linear in its parameters.  The
   derivatives come from a Savitzky-Golay smoothing differentiator (Savitzky and Golay, "Smoothing
   and differentiation of data by simplified least squares procedures", Anal. Chem. 36(8), 1964),
   and every signal of one regression goes through the same filter, so that its lag is common:

   * the torque balance (2.9):  D_A (P1 - P2) = J phi'' + B phi' + A_f S_f(phi') + tau_g,
     linear in (J, B, A_f, tau_g) for a given Stribeck shape (tau1, tau2), which is searched on a grid;
   * the continuity of each chamber (2.10)-(2.11):
         D_A phi' = D_P w - C_t (P1 - P2) - (V01 + D_A phi) P1' / beta_e
         D_A phi' = D_P w - C_t (P1 - P2) + (V02 - D_A phi) P2' / beta_e
     with w = DZ(u; b) the drive's output (ehs_core.deadzone): linear in (D_P, C_t, 1/beta_e) for a
     given dead band b, which is searched on a grid.
2. **Output error** by simulation, multiple shooting (Bock and Plitt, "A multiple shooting algorithm
   for direct solution of optimal control problems", IFAC 1984; for identification, Bock 1983 and
   the survey of Schittkowski, *Numerical Data Fitting in Dynamical Systems*, 2002): the records are
   cut into short segments, each simulated from its own initial state (free parameters), with the
   recorded command held over each sample as on the bench; the residuals are the measured angle
   and both pressures minus the simulated ones, each divided by its noise level, and the mismatch
   of the state at the end of a segment and the start of the next.  All segments are integrated at
   once (numpy lanes), with RK4 at ``substeps`` per sample; scipy.optimize.least_squares (trust
   region reflective, bounds) with a finite-difference Jacobian that knows its sparsity.  With the
   drive's lag (``--motor-lag``, :class:`EHALagFixed`) the pump speed is a fifth state whose value at
   a segment's start follows from the record's commands (not a free initial state).
3. **Uncertainty and identifiability**: the covariance s^2 (J^T J)^-1 of the output-error fit (the
   initial states included, so their uncertainty widens the parameters'), 95 % intervals, the
   condition of the parameters' normalised information matrix and the directions it cannot see.

Nothing here reads a clock or ROS.  The model equations are :class:`ehs_core.models.eha.EHAModel`'s,
written for arrays (:func:`eha_rhs`; a test holds the two equal).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

GRAVITY = 9.80665


# ----------------------------------------------------------------------------- data
@dataclass
class Record:
    """One recorded run, every sample contiguous: the command u_k held over [t_k, t_k+1) and the
    measurements at t_k."""
    name: str
    dt: float
    u: np.ndarray
    angle: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    source: str = ""
    sha256: str = ""
    scenario_yaml: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.u)
        for name in ("angle", "p1", "p2"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{self.name}: {name} has {len(getattr(self, name))} samples, u {n}")

    @property
    def n(self) -> int:
        return len(self.u)

    def piece(self, i0: int, i1: int, name: str | None = None) -> "Record":
        return Record(name or self.name, self.dt, self.u[i0:i1], self.angle[i0:i1], self.p1[i0:i1], self.p2[i0:i1],
                      self.source, self.sha256, self.scenario_yaml, dict(self.meta))


def contiguous(ks, min_len: int) -> list:
    """(start, end) index ranges of runs of consecutive sample numbers, at least ``min_len`` long."""
    out, i0 = [], 0
    for i in range(1, len(ks) + 1):
        if i == len(ks) or ks[i] != ks[i - 1] + 1:
            if i - i0 >= min_len:
                out.append((i0, i))
            i0 = i
    return out


# ----------------------------------------------------------------------------- the model
# the parameters the EHA identification estimates, in order; J is the total inertia about the
# shaft (J_A plus the load's m r^2) and tau_g the gravity torque (load_sign m g r)
EHA_PARAMS = ("J", "B", "A_f", "tau1", "tau2", "tau_g", "D_P", "C_t", "beta_e", "dead_band")
UNITS = {"J": "kg m^2", "B": "N m s/rad", "A_f": "N m", "tau1": "s/rad", "tau2": "s/rad", "tau_g": "N m",
         "D_P": "m^3/rad", "C_t": "m^3/(s Pa)", "beta_e": "Pa", "dead_band": "rad/s"}
DOCS = {"J": "inertia about the shaft (J_A + m r^2)", "B": "viscous friction B_f", "A_f": "Coulomb friction A_f",
        "tau1": "S_f's first tanh slope", "tau2": "S_f's second tanh slope", "tau_g": "gravity torque of the load",
        "D_P": "pump displacement per commanded rad (D_P x the drive's speed gain)",
        "C_t": "total leakage", "beta_e": "effective bulk modulus", "dead_band": "the drive's dead band b"}
# physical bounds of the output-error search
BOUNDS = {"J": (1e-5, 1e3), "B": (0.0, 1e5), "A_f": (0.0, 1e5), "tau1": (0.5, 5000.0), "tau2": (0.0, 500.0),
          "tau_g": (-1e4, 1e4), "D_P": (1e-10, 1e-3), "C_t": (0.0, 1e-8), "beta_e": (1e7, 1e11),
          "dead_band": (0.0, 1e4), "motor_tc": (1e-5, 1.0)}
# --motor-lag: the drive's first-order lag (EHAModel's motor_tc, the 5th state, integrated exactly:
# simulate); its lower bound, 1 % of a sample, is no lag.  The equation error searches it on this
# grid [s].
LAG_GRID = (0.0002, 0.0005, 0.001, 0.002, 0.003, 0.005, 0.007, 0.01, 0.015, 0.02, 0.03, 0.05, 0.1)
UNITS["motor_tc"] = "s"
DOCS["motor_tc"] = "the drive's first-order lag (pump speed behind the command)"


class EHAFixed:
    """The EHA's identification model: what is estimated (EHA_PARAMS) and what is not - the geometry
    (D_A, V01, V02: drawings and data sheets), the valves V3-V6, the pilot-operated check valves, the
    drive's limit and lag, at the prior parameter set's values.  :class:`EHALagFixed` estimates the
    lag too."""
    kind = "eha"
    lag = False
    params, bounds, units, docs = EHA_PARAMS, BOUNDS, UNITS, DOCS
    n_states = 4
    n_free_states = 4       # the segments' initial states the search moves (the rest: derived_x0)
    substeps = 8            # RK4 steps per sample: A_f tau1 / J ~ 2e4 1/s is stable at h = 125 us
    state_scale = (1e-3, 1e-2, 1e5, 1e5)        # rad, rad/s, Pa, Pa: the initial states' units in the search

    def __init__(self, prior):
        p = prior
        self.prior = prior
        self.D_A, self.V01, self.V02 = p.D_A, p.V01, p.V02
        self.Vmin1, self.Vmin2 = p.V_min_frac * p.V01, p.V_min_frac * p.V02
        self.P_tank, self.P_relief, self.K_relief, self.K_check = p.P_tank, p.P_relief, p.K_relief, p.K_check
        self.po_lock_speed, self.C_At_frac = p.po_lock_speed, p.C_At_frac
        self.omega_max = p.omega_max
        self.limit = p.omega_max
        if p.motor_tc > 0.0 and not self.lag:
            raise ValueError("the prior set has a motor lag (motor_tc > 0): without --motor-lag the identification "
                             "models the drive as a dead zone without lag (docs/identification.md)")

    def rhs(self, x, w, th):
        return eha_rhs(x, w, th, self)

    def outputs(self, x, th):
        return x[0], x[2], x[3]

    def x0_from(self, s, a: int) -> tuple:
        return (s.phi[a], s.v[a], s.p1[a], s.p2[a])

    def derived_x0(self, th: dict, recs: list, starts: list):
        """The initial states that follow from the records and the parameters (none here)."""
        return None

    def equation_error(self, recs, window):
        return equation_error(recs, self, window)

    def fixed_values(self) -> dict:
        p = self.prior
        return {"D_A": p.D_A, "V01": p.V01, "V02": p.V02, "omega_max": p.omega_max, "P_relief": p.P_relief,
                "K_relief": p.K_relief, "K_check": p.K_check, "P_tank": p.P_tank}

    def prior_theta(self, load: tuple) -> dict:
        p, (m, r, sign) = self.prior, load
        return {"J": p.J_A + m * r * r, "B": p.B, "A_f": p.A_f, "tau1": p.tau1, "tau2": p.tau2,
                "tau_g": sign * m * GRAVITY * r, "D_P": p.D_P, "C_t": p.C_t, "beta_e": p.beta_e, "dead_band": 0.0}

    def param_set_values(self, theta: dict, load: tuple) -> dict:
        """The nominal model's parameters (what config/plants sets hold): J_A is the shaft's inertia
        less the declared load's m r^2."""
        m, r, _sign = load
        p = self.prior
        vals = {f: getattr(p, f) for f in ("B", "A_f", "J_A", "D_A", "D_P", "beta_e", "C_t", "V01", "V02",
                                           "tau1", "tau2")}
        vals.update(B=theta["B"], A_f=theta["A_f"], J_A=theta["J"] - m * r * r, D_P=theta["D_P"],
                    beta_e=theta["beta_e"], C_t=theta["C_t"], tau1=theta["tau1"], tau2=theta["tau2"])
        return {k: float(v) for k, v in vals.items()}

    def plant_overrides(self, vals: dict, load: tuple) -> dict:
        return dict(vals, m_load=load[0], r_drum=load[1], load_sign=load[2])


class EHALagFixed(EHAFixed):
    """The EHA with the drive's first-order lag estimated too (``./ehs identify --motor-lag``): the pump
    speed omega_m is the 5th state, omega_m' = (DZ(u; b) - omega_m) / motor_tc, as EHAModel's with
    motor_tc > 0 (the simulated plant applies the dead zone to the command, the model lags it)."""
    lag = True
    params = EHA_PARAMS + ("motor_tc",)
    n_states = 5
    n_free_states = 4
    state_scale = EHAFixed.state_scale + (10.0,)        # rad/s: the pump speed's unit

    def x0_from(self, s, a: int) -> tuple:
        return (s.phi[a], s.v[a], s.p1[a], s.p2[a], 0.0)        # the pump speed: derived_x0 gives it

    def derived_x0(self, th: dict, recs: list, starts: list):
        """The pump speed at each segment's start is not a free initial state: it is the drive's lag
        run over the record's commands up to there (lagged(DZ(u; b)), from rest at the record's start),
        a function of the parameters - so a segment cannot buy a better fit with a pump speed the
        commands never made (with it free, the fit of the full records went to a wrong optimum)."""
        ws = [lagged(drive(r.u, th, self), th["motor_tc"], r.dt) for r in recs]
        return np.array([[ws[ri][a] for ri, a in starts]])

    def prior_theta(self, load: tuple) -> dict:
        return dict(super().prior_theta(load), motor_tc=self.prior.motor_tc)      # 0: the prior has no lag

    def param_set_values(self, theta: dict, load: tuple) -> dict:
        return dict(super().param_set_values(theta, load), motor_tc=float(theta["motor_tc"]))


MECH_PARAMS = ("J", "B", "A_f", "tau1", "tau2", "tau_g")


class MechanicsFixed(EHAFixed):
    """The EHA's mechanics alone, driven by the MEASURED pressure difference: the torque balance (2.9),
    J phi'' = D_A (P1 - P2) - B phi' - A_f S_f(phi') - tau_g, simulated from each segment's (phi, phi')
    with the measured D_A (P1 - P2) held over each sample, its output the angle.  The hydraulics (D_P,
    C_t, beta_e), the drive's dead band and lag do not enter: the measured pressures cut the loop, so
    the inertia and the friction shape are fitted without the directions they trade off against there
    (J against the lag and beta_e).  Splitting a hydraulic servo's identification at the measured
    chamber pressures into a mechanical and a hydraulic part is the practice of Jelali and Kroll,
    *Hydraulic Servo-systems: Modelling, Identification and Control* (Springer, 2003), ch. 7-8.
    Used by :func:`identify` for the start of the full output error (:func:`mechanics_start`).  The
    records it takes are :func:`mechanics_records`: the command slot holds the pressure difference
    [Pa], the pressure channels are zero (the model outputs zero there: they add nothing)."""
    params = MECH_PARAMS
    n_states = 2
    n_free_states = 2
    state_scale = (1e-3, 1e-2)

    def __init__(self, prior):
        import dataclasses
        super().__init__(dataclasses.replace(prior, motor_tc=0.0))     # the drive is not in this model
        self.prior = prior
        self.limit = math.inf          # drive(): the pressure difference passes unclipped, no dead band

    def rhs(self, x, w, th):
        _phi, v = x
        torque = self.D_A * w - th["B"] * v - th["A_f"] * (np.tanh(th["tau1"] * v) - np.tanh(th["tau2"] * v)) \
            - th["tau_g"]
        return v, torque / th["J"]

    def outputs(self, x, th):
        z = 0.0 * x[0]
        return x[0], z, z

    def x0_from(self, s, a: int) -> tuple:
        return (s.phi[a], s.v[a])


def mechanics_records(recs: list) -> list:
    """The records as :class:`MechanicsFixed` reads them: the measured P1 - P2 in the command's slot."""
    return [Record(r.name, r.dt, r.p1 - r.p2, r.angle, np.zeros_like(r.p1), np.zeros_like(r.p2), source=r.source,
                   sha256=r.sha256, meta=dict(r.meta)) for r in recs]


def lagged(w, tau: float, dt: float):
    """A first-order lag of time constant ``tau`` on a signal held over each sample, sampled: exact for
    the zero-order hold, y[k] = a y[k-1] + (1 - a) w[k-1] with a = exp(-dt / tau), at rest at the start."""
    if tau <= 0.0:
        return w
    from scipy.signal import lfilter, lfilter_zi
    a = math.exp(-dt / tau)
    b_, a_ = [0.0, 1.0 - a], [1.0, -a]
    return lfilter(b_, a_, w, zi=lfilter_zi(b_, a_) * w[0])[0]


def dead_zone(u, b):
    """DZ(u; b) on arrays (ehs_core.deadzone.dead_zone)."""
    return np.sign(u) * np.maximum(np.abs(u) - b, 0.0)


def drive(u, th: dict, fx):
    """What the drive delivers for the command u: saturated to its limit, then the dead band."""
    return dead_zone(np.clip(u, -fx.limit, fx.limit), th["dead_band"])


def eha_rhs(x, w, th: dict, fx):
    """(2.9)-(2.12) with the valves, as EHAModel.derivatives, for arrays: x = (phi, phi', P1, P2)."""
    phi, v, P1, P2 = x
    DA = fx.D_A
    dp = P1 - P2
    torque = DA * dp - th["B"] * v - th["A_f"] * (np.tanh(th["tau1"] * v) - np.tanh(th["tau2"] * v)) - th["tau_g"]
    acc = torque / th["J"]
    v1 = np.maximum(fx.V01 + DA * phi, fx.Vmin1)
    v2 = np.maximum(fx.V02 - DA * phi, fx.Vmin2)
    q3 = fx.K_relief * np.maximum(P1 - fx.P_relief, 0.0)
    q4 = fx.K_relief * np.maximum(P2 - fx.P_relief, 0.0)
    q5 = fx.K_check * np.maximum(fx.P_tank - P1, 0.0)
    q6 = fx.K_check * np.maximum(fx.P_tank - P2, 0.0)
    leak = th["C_t"] * dp
    qp = th["D_P"] * w
    if fx.po_lock_speed > 0.0:
        closed = np.abs(w) < fx.po_lock_speed
        qp = np.where(closed, 0.0, qp)
        leak = np.where(closed, leak * fx.C_At_frac, leak)
    b = th["beta_e"]
    dP1 = b / v1 * (qp - leak + q5 - q3 - DA * v)
    dP2 = b / v2 * (-qp + leak + q6 - q4 + DA * v)
    return v, acc, dP1, dP2


def simulate(x0, u, dt: float, th: dict, fx, substeps: int):
    """Integrate every lane from x0 (fx.n_states arrays of n lanes) under the commands u (n lanes x L
    samples, each held over its sample) with RK4; returns the outputs (angle, P1, P2: 3 x n x (L + 1),
    at every sample and after the last) as the sensors see them, and the state at the end.

    The lag model (``fx.lag``): the pump speed omega_m, the last state, is integrated exactly - the
    drive's output w is held over the sample, so omega_m(t + s) = w + (omega_m(t) - w) exp(-s / tau) -
    and RK4 integrates the other states with omega_m at its stage times.  Exact for any lag, stable
    down to none (RK4 on the lag alone would need tau > h / 2.78 and be wrong well before); with
    motor_tc = 0 the pump speed is the drive's output at once, the arithmetic of the model without lag."""
    n, L = u.shape
    h = dt / substeps
    x = tuple(np.array(c, dtype=float) for c in x0)
    out = np.empty((3, n, L + 1))
    rhs = fx.rhs
    lag = fx.lag
    tau = th["motor_tc"] if lag else 0.0
    e_half, e_full = (math.exp(-0.5 * h / tau), math.exp(-h / tau)) if tau > 0.0 else (0.0, 0.0)
    if lag:
        x, wm = x[:-1], x[-1]
    for j in range(L + 1):
        out[0, :, j], out[1, :, j], out[2, :, j] = fx.outputs(x, th)
        if j == L:
            break
        w = drive(u[:, j], th, fx)
        if tau <= 0.0:
            wm = w
        for _ in range(substeps):
            w_half, w_full = (w + (wm - w) * e_half, w + (wm - w) * e_full) if lag else (w, w)
            k1 = rhs(x, wm, th)
            k2 = rhs(tuple(a + 0.5 * h * b for a, b in zip(x, k1)), w_half, th)
            k3 = rhs(tuple(a + 0.5 * h * b for a, b in zip(x, k2)), w_half, th)
            k4 = rhs(tuple(a + h * b for a, b in zip(x, k3)), w_full, th)
            x = tuple(a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))
            wm = w_full
    return out, np.array(x + (wm,) if lag else x)


# ----------------------------------------------------------------------------- equation error
def savgol(x, window: int, order: int, deriv: int, dt: float):
    from scipy.signal import savgol_filter
    return savgol_filter(x, window, order, deriv=deriv, delta=dt, mode="interp")


@dataclass
class Smoothed:
    """The smoothed signals and derivatives of one record (one Savitzky-Golay filter for all)."""
    phi: np.ndarray
    v: np.ndarray
    acc: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    dp1: np.ndarray
    dp2: np.ndarray


def smooth(rec: Record, window: int, order: int = 3) -> Smoothed:
    dt = rec.dt
    return Smoothed(savgol(rec.angle, window, order, 0, dt), savgol(rec.angle, window, order, 1, dt),
                    savgol(rec.angle, window, order, 2, dt), savgol(rec.p1, window, order, 0, dt),
                    savgol(rec.p2, window, order, 0, dt), savgol(rec.p1, window, order, 1, dt),
                    savgol(rec.p2, window, order, 1, dt))


def noise_levels(recs: list, window: int = 7) -> tuple:
    """(sigma_phi, sigma_p): the measurement noise.  The residual of a short Savitzky-Golay smoother
    (``window`` samples, cubic: it follows the dynamics up to ~100 Hz at 1 kHz) has variance
    sigma^2 (1 - h0), h0 its central weight; the angle's is floored at the encoder's resolution over
    sqrt(12) (its quantisation)."""
    from scipy.signal import savgol_coeffs
    h0 = float(savgol_coeffs(window, 3)[window // 2])
    ra, rp = [], []
    for r in recs:
        ra.append(r.angle - savgol(r.angle, window, 3, 0, r.dt))
        rp.append(r.p1 - savgol(r.p1, window, 3, 0, r.dt))
        rp.append(r.p2 - savgol(r.p2, window, 3, 0, r.dt))
    k = 1.0 / math.sqrt(1.0 - h0)
    sa = k * float(np.sqrt(np.mean(np.concatenate(ra) ** 2)))
    sp = k * float(np.sqrt(np.mean(np.concatenate(rp) ** 2)))
    steps = np.abs(np.diff(np.concatenate([r.angle for r in recs])))
    steps = steps[steps > 0]
    q = float(np.min(steps)) if len(steps) else 0.0
    return max(sa, q / math.sqrt(12.0), 1e-7), max(sp, 1.0)


@dataclass
class EquationError:
    theta: dict            # the estimates (initial values of the output-error fit)
    torque_rms: float      # residual rms of the torque balance [N m]
    flow_rms: float        # residual rms of the continuity [m^3/s]
    grids: dict            # what was searched
    excitation: dict = field(default_factory=dict)   # per parameter: how well the records excite it (0..1+)


def _rel_se(A, y, sol) -> np.ndarray:
    """Relative standard errors |se_i / theta_i| of a linear least-squares fit (the regression's own
    residual variance; the rank/condition check of the regressors)."""
    n, p = A.shape
    res = y - A @ sol
    s2 = float(res @ res) / max(n - p, 1)
    try:
        cov = np.linalg.inv(A.T @ A) * s2
    except np.linalg.LinAlgError:
        return np.full(p, np.inf)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(divide="ignore"):
        return np.where(sol != 0, se / np.abs(sol), np.inf)


def _smoothed_drive(recs: list, b: float, limit: float, window: int, cut: int, tau: float = 0.0) -> np.ndarray:
    """What the drive delivers for each record's commands (saturation, dead band b, the lag tau), through
    the regressions' Savitzky-Golay filter, ends cut."""
    return np.concatenate([savgol(lagged(dead_zone(np.clip(r.u, -limit, limit), b), tau, r.dt), window, 3, 0,
                                  r.dt)[cut:-cut] for r in recs])


def _crossing(recs: list, b: float, limit: float, cut: int) -> float:
    """The share of commands on the rarer side of the dead band b (below 0.8 b or above 1.2 b); with no
    dead band, the share of commands above 5 % of the limit."""
    uu = np.abs(np.concatenate([r.u[cut:-cut] for r in recs]))
    if b > 0:
        return min(float(np.mean(uu < 0.8 * b)), float(np.mean(uu > 1.2 * b)))
    return float(np.mean(uu > 0.05 * limit))


def _acc_snr(recs: list, acc: np.ndarray, window: int) -> float:
    """The smoothed acceleration's rms over the noise the differentiator makes of the angle's noise."""
    from scipy.signal import savgol_coeffs
    h2 = savgol_coeffs(window, 3, deriv=2, delta=recs[0].dt)
    return float(np.sqrt(np.mean(acc ** 2))) / (noise_levels(recs)[0] * float(np.linalg.norm(h2)))


def equation_error(recs: list, fx, window: int, valve_margin: float = 2e5) -> EquationError:
    """Step 1: the torque balance and the continuity by linear least squares (module docstring)."""
    S = [smooth(r, window) for r in recs]
    cut = window                   # the filter's ends are extrapolations

    def cat(f):
        return np.concatenate([f(s, r)[cut:-cut] for s, r in zip(S, recs)])
    acc, v = cat(lambda s, r: s.acc), cat(lambda s, r: s.v)
    phi = cat(lambda s, r: s.phi)
    p1, p2, dp1, dp2 = cat(lambda s, r: s.p1), cat(lambda s, r: s.p2), cat(lambda s, r: s.dp1), cat(lambda s, r: s.dp2)
    dp = p1 - p2
    y = fx.D_A * dp
    best = None
    tau1s = (20.0, 40.0, 60.0, 80.0, 100.0, 150.0, 200.0, 300.0, 500.0)
    ratios = (0.01, 0.02, 0.05, 0.1, 0.2)
    for t1 in tau1s:
        for rt in ratios:
            t2 = t1 * rt
            A = np.column_stack([acc, v, np.tanh(t1 * v) - np.tanh(t2 * v), np.ones_like(v)])
            sol, *_ = np.linalg.lstsq(A, y, rcond=None)
            res = float(np.sqrt(np.mean((A @ sol - y) ** 2)))
            if best is None or res < best[0]:
                best = (res, t1, t2, sol, A)
    t_rms, t1, t2, sol_t, A_t = best
    J, B, Af, tg = sol_t
    rse_t = _rel_se(A_t, y, sol_t)
    # the continuity, where no valve V3-V6 acts (they are not in the regression)
    ok = ((p1 > fx.P_tank + valve_margin) & (p2 > fx.P_tank + valve_margin) & (p1 < fx.P_relief - valve_margin)
          & (p2 < fx.P_relief - valve_margin))
    V1 = fx.V01 + fx.D_A * phi
    V2 = fx.V02 - fx.D_A * phi
    yy = np.concatenate([fx.D_A * v[ok], fx.D_A * v[ok]])

    def continuity(b, tau):
        w = _smoothed_drive(recs, b, fx.omega_max, window, cut, tau)
        A = np.vstack([np.column_stack([w[ok], -dp[ok], -(V1 * dp1)[ok]]),
                       np.column_stack([w[ok], -dp[ok], (V2 * dp2)[ok]])])
        sol, *_ = np.linalg.lstsq(A, yy, rcond=None)
        return float(np.sqrt(np.mean((A @ sol - yy) ** 2))), b, sol, A, tau
    b_grid = np.linspace(0.0, 0.4 * fx.omega_max, 81)
    bbest = min((continuity(b, 0.0) for b in b_grid), key=lambda t: t[0])
    dt = recs[0].dt
    lag_fit = None
    if fx.lag:
        # the lag on its grid at that dead band, then the dead band again at that lag (coordinate search);
        # kept only for a lag beyond one sample (below)
        lag_fit = min((continuity(bbest[1], tau) for tau in LAG_GRID), key=lambda t: t[0])
        lag_fit = min((continuity(b, lag_fit[4]) for b in b_grid), key=lambda t: t[0])
        if lag_fit[4] > dt + 1e-12:
            bbest = lag_fit
    f_rms, b, sol_f, A_f, _tau = bbest
    DP, Ct, inv_beta = sol_f
    rse_f = _rel_se(A_f, yy, sol_f)
    # the grid-searched ones: the Stribeck knee is seen where 0.2/tau1 < |phi'| < 2/tau1 (the steep tanh
    # turns there), the dead band where the command crosses it (both sides, in motion)
    knee = float(np.mean((np.abs(v) > 0.2 / t1) & (np.abs(v) < 2.0 / t1)))
    crossing = _crossing(recs, b, fx.omega_max, cut)
    # excitation figure per parameter: 1 / (10 x relative standard error) for the regressions (1 =
    # a 10 % standard error), the share of samples for the grids (x20: 1 = 5 % of the samples);
    # the inertia is seen where the acceleration stands out of the noise the differentiator makes of
    # the angle's (quantisation) noise: SNR of phi'' (10 = 1)
    exc = {"J": min(0.1 / rse_t[0], _acc_snr(recs, acc, window) / 10.0), "B": 0.1 / rse_t[1], "A_f": 0.1 / rse_t[2], "tau_g": 0.1 / rse_t[3],
           "D_P": 0.1 / rse_f[0], "C_t": 0.1 / rse_f[1], "beta_e": 0.1 / rse_f[2],
           "tau1": 20.0 * knee, "tau2": 0.1 / rse_t[2], "dead_band": 20.0 * crossing}
    pr = fx.prior
    theta = {"J": J, "B": B, "A_f": Af, "tau1": t1, "tau2": t2, "tau_g": tg, "D_P": DP, "C_t": Ct,
             "beta_e": 1.0 / inv_beta if inv_beta > 0 else pr.beta_e, "dead_band": b}
    grids = {"tau1": tau1s, "tau2/tau1": ratios, "dead_band": (0.0, 0.4 * fx.omega_max, 81)}
    if fx.lag:
        # the lag is seen when it explains part of the continuity's residual that a lag of at most one
        # sample does not (up to a sample, a lag cannot be told from the sampling's own timing: the
        # command is held over the sample, the pressures' derivative is central - on a drive without
        # lag this regression prefers ~1 ms): 10 x the share of that residual variance it removes, in
        # the record where it removes most (a slow record says nothing of a lag and would dilute it;
        # 1 = 10 %, judge's 0.3 = 3 %, far beyond chance with ~1e4 samples)
        seen = lag_fit[4] > dt + 1e-12
        # no lag beyond a sample seen: none (identify() then fits without one, the same as without
        # --motor-lag; the regressions above are the no-lag ones)
        theta["motor_tc"] = lag_fit[4] if seen else 0.0
        share = 0.0
        if seen:
            sub = min((continuity(lag_fit[1], tau) for tau in LAG_GRID if tau <= dt + 1e-12), key=lambda t: t[0])
            rec_id = np.tile(np.concatenate([np.full(r.n, i)[cut:-cut] for i, r in enumerate(recs)])[ok], 2)
            r1, r0 = A_f @ sol_f - yy, sub[3] @ sub[2] - yy
            share = max((1.0 - float(np.mean(r1[rec_id == i] ** 2)) / float(np.mean(r0[rec_id == i] ** 2))
                         for i in range(len(recs)) if np.any(rec_id == i)), default=0.0)
        exc["motor_tc"] = 10.0 * max(share, 0.0)
        grids["motor_tc"] = LAG_GRID
    # a regression that came out unphysical starts the refinement from the prior set
    for k, fallback in (("J", pr.J_A), ("B", pr.B), ("A_f", pr.A_f), ("D_P", pr.D_P), ("C_t", pr.C_t)):
        lo, hi = BOUNDS[k]
        if not lo < theta[k] < hi:
            theta[k] = fallback
    return EquationError({k: float(v) for k, v in theta.items()}, t_rms, f_rms, grids,
                         {k: float(min(v, 1e6)) for k, v in exc.items()})


# ----------------------------------------------------------------------------- output error
@dataclass
class Segments:
    """The records cut into segments of L samples (lanes), with the chain of neighbours."""
    u: np.ndarray           # lanes x L
    y: np.ndarray           # 3 x lanes x (L + 1): measured phi, P1, P2 at the segment's samples and the next
    x0: np.ndarray          # states x lanes: smoothed initial states
    follows: np.ndarray     # lane i's successor in the same record (when it is a lane too), or -1
    start: list             # lane -> (record index, first sample)


def segments(recs: list, L: int, window: int, fx, budget: int = 0) -> Segments:
    """Every record cut into segments of L samples; with a ``budget`` (samples), that many samples'
    worth of segments spread evenly over the records (a chain is kept where neighbours both stay)."""
    us, ys, x0s, start = [], [], [], []
    for ri, r in enumerate(recs):
        s = smooth(r, window)
        for i in range((r.n - 1) // L):
            a, b = i * L, (i + 1) * L
            us.append(r.u[a:b])
            ys.append((r.angle[a:b + 1], r.p1[a:b + 1], r.p2[a:b + 1]))
            x0s.append(fx.x0_from(s, a))
            start.append((ri, a))
    if not us:
        raise ValueError(f"no record is longer than one segment ({L} samples)")
    keep = list(range(len(us)))
    if budget and len(us) * L > budget:
        k = max(1, budget // L)
        keep = sorted(set(int(round(x)) for x in np.linspace(0, len(us) - 1, k)))
    pos = {start[i]: j for j, i in enumerate(keep)}
    follows = [pos.get((start[i][0], start[i][1] + L), -1) for i in keep]
    return Segments(np.array([us[i] for i in keep]), np.transpose(np.array([ys[i] for i in keep]), (1, 0, 2)),
                    np.array([x0s[i] for i in keep]).T, np.array(follows), [start[i] for i in keep])




@dataclass
class OutputError:
    theta: dict
    se: dict                 # standard errors
    cost: float
    nfev: int
    status: str
    s2: float                # residual variance (normalised units)
    condition: float         # of the normalised information matrix of the parameters
    weak: list               # (eigenvalue ratio, {param: weight}) of its poorly seen directions
    correlation: dict        # the largest |correlations|: (a, b) -> r
    at_bound: list
    rms: dict                # residual rms per channel in physical units
    n_segments: int
    x0: dict = None          # (record, first sample) -> the segment's fitted initial state
    stop: int = 0            # least_squares' status: which criterion ended the stage (STOP), 0 the budget
    tolerances: dict = None  # {"ftol", "xtol", "gtol", "max_nfev"} the stage ran with

    @property
    def converged(self) -> bool:
        """The stage ended on a convergence criterion (ftol, xtol or gtol), not on its budget."""
        return self.stop > 0

    @property
    def stopped_by(self) -> str:
        return STOP.get(self.stop, f"status {self.stop}")


RES_CAP = 1e6                          # the largest residual (in noise units) an evaluation returns


# ------------------------------------------------------------------ the Jacobian's simulations, in parallel
# A Jacobian is nf + ns independent simulations (one per parameter, one per initial-state component):
# they go to a pool of worker processes, each holding the stage's commands (sent once, when the pool
# starts).  Spawned, not forked: a caller may have threads (a test process with a ROS executor).
_W: dict = {}


def _worker_init(u, dt, fx, substeps):
    import os
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _W.update(u=u, dt=dt, fx=fx, substeps=substeps)


def _worker_sim(task):
    x0, th = task
    return simulate(x0, _W["u"], _W["dt"], th, _W["fx"], _W["substeps"])


class _Sims:
    """simulate() for many (x0, theta) at once: in ``workers`` processes, or here when workers <= 1."""

    def __init__(self, u, dt, fx, substeps, workers: int):
        self.u, self.dt, self.fx, self.substeps = u, dt, fx, substeps
        self.pool = None
        if workers > 1:
            import multiprocessing as mp
            self.pool = mp.get_context("spawn").Pool(workers, _worker_init, (u, dt, fx, substeps))

    def many(self, tasks: list) -> list:
        if self.pool is None:
            return [simulate(x0, self.u, self.dt, th, self.fx, self.substeps) for x0, th in tasks]
        return self.pool.map(_worker_sim, tasks, chunksize=1)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.terminate()
            self.pool.join()
            self.pool = None


def default_workers() -> int:
    """The cores this process may use (os.sched_getaffinity), at most 8."""
    import os
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:
        n = os.cpu_count() or 1
    return max(1, min(n, 8))

# The output error's stopping criteria (scipy.optimize.least_squares' own, stated in the report): the
# cost's relative decrease in a step below FTOL, the step below XTOL relative to the parameters, or the
# scaled gradient below GTOL.  FTOL: the cost is ~m/2 at the optimum for m residuals in noise units
# (~1e5 for the shipped experiments), so 1e-6 of it is ~0.05 units of chi^2 - far below the 1.92 units
# that a 95 % interval spans: a step that gains less changes no estimate that the report can tell.
# Before 2026-12-25 all three were 1e-10, so that every stage ran to its budget (issue 30).
FTOL, XTOL, GTOL = 1e-6, 1e-8, 1e-8
STOP = {0: "budget: the evaluation budget (max_nfev) ran out before any convergence criterion",
        1: "gtol: the scaled gradient fell below gtol", 2: "ftol: the cost's relative decrease fell below ftol",
        3: "xtol: the step fell below xtol", 4: "ftol and xtol: the cost's decrease and the step both fell "
        "below their tolerances", -1: "failed: the search could not proceed"}


def output_error(recs: list, fx, theta0: dict, free: tuple, sigma: tuple, L: int, window: int,
                 substeps: int, max_nfev: int = 60, defect_weight: float = 3.0, x0_init: dict | None = None,
                 budget: int = 0, log=None, label: str = "", ftol: float = FTOL, xtol: float = XTOL,
                 gtol: float = GTOL, workers: int = 1) -> OutputError:
    """Step 2 (module docstring): multiple shooting, least_squares over the free parameters and every
    segment's initial state.  ``log`` gets a progress line at most every 2 s: the evaluations against the
    budget as a bar, the cost, the time so far and, at the pace so far, the time to the budget (the most
    the stage can take; it ends sooner when it converges)."""
    from scipy.optimize import least_squares
    prog = {"n": 0, "t0": time.perf_counter(), "shown": 0.0}

    def progress(cost: float) -> None:
        prog["n"] += 1
        now = time.perf_counter() - prog["t0"]
        if log is None or (1 < prog["n"] < max_nfev and now - prog["shown"] < 2.0):
            return                               # the first, the last, and one a 2 s between
        prog["shown"] = now
        n = prog["n"]
        bar = "#" * round(20 * min(n, max_nfev) / max_nfev)
        left = now / n * max(max_nfev - n, 0)
        log(f"  {label}[{bar:<20}] evaluation {n}/{max_nfev}, cost {cost:.4g}, {now:.0f} s"
            + (f", at most ~{left:.0f} s more" if n < max_nfev else ""))

    seg = segments(recs, L, window, fx, budget)
    if x0_init:
        # initial states fitted by an earlier stage where a segment starts at one of its starts
        for j, st in enumerate(seg.start):
            if st in x0_init:
                seg.x0[:, j] = x0_init[st]
    nl = seg.u.shape[0]
    dt = recs[0].dt
    nf = len(free)
    # each parameter in units of its start (a zero start: the prior's value, else a typical size - a
    # unit step of 1 m^3/(s Pa) in C_t would make every finite difference diverge)
    prior_th = fx.prior_theta((0.0, 0.05, 1.0))
    typical = {"dead_band": 0.01 * fx.limit, "C_t": 1e-12, "tau_c": 1.0, "tau_s": 1.0, "tau_g": 1.0}
    scale = np.array([abs(theta0[k]) or abs(prior_th.get(k, 0.0)) or typical.get(k, 1.0) for k in free])
    ns = fx.n_free_states                 # the free initial states per segment; the rest are derived
    ss = np.array(fx.state_scale)[:ns]
    bounds = fx.bounds
    lo = np.concatenate([[bounds[k][0] / s for k, s in zip(free, scale)], np.full(ns * nl, -np.inf)])
    hi = np.concatenate([[bounds[k][1] / s for k, s in zip(free, scale)], np.full(ns * nl, np.inf)])
    z0 = np.concatenate([[theta0[k] / s for k, s in zip(free, scale)], (seg.x0[:ns] / ss[:, None]).T.ravel()])
    z0 = np.clip(z0, lo, hi)
    sig = np.array([sigma[0], sigma[1], sigma[1]])
    chain = np.nonzero(seg.follows >= 0)[0]
    nxt = seg.follows[chain]

    def unpack(z):
        th = dict(theta0)
        for k, s, v in zip(free, scale, z[:nf]):
            th[k] = v * s
        x0 = z[nf:].reshape(nl, ns).T * ss[:, None]
        extra = fx.derived_x0(th, recs, seg.start)
        return th, (x0 if extra is None else np.vstack([x0, extra]))

    def lane_major(d):
        """3 x lanes x (L + 1) outputs -> lanes x 3 L residual rows (the last sample is the next segment's)."""
        return np.transpose(d[:, :, :-1] / sig[:, None, None], (1, 0, 2)).reshape(nl, 3 * L)

    def residuals(z):
        th, x0 = unpack(z)
        out, end = simulate(x0, seg.u, dt, th, fx, substeps)
        d = (end[:ns, chain] - x0[:ns, nxt]) / ss[:, None] * defect_weight
        res = np.concatenate([lane_major(out - seg.y).ravel(), d.T.ravel()])
        # a simulation that diverged (a trial step into a stiff corner) is a large, finite residual: not
        # inf/NaN, and not so large that the cost overflows
        res = np.clip(np.where(np.isfinite(res), res, RES_CAP), -RES_CAP, RES_CAP)
        progress(0.5 * float(res @ res))
        return res

    m_data = nl * 3 * L
    m = m_data + ns * len(chain)

    def jacobian(z):
        """Finite differences, grouped: a segment's simulation depends on its own initial state only, so
        one perturbed simulation gives a state component's columns for every segment at once; a defect's
        dependence on the next segment's initial state is -weight (analytic).  Sparse (CSR)."""
        from scipy.sparse import coo_matrix
        th, x0 = unpack(z)
        base_out, base_end = simulate(x0, seg.u, dt, th, fx, substeps)
        eps = np.sqrt(np.finfo(float).eps)

        def diffs(out, end, hstep):
            blk = lane_major(out - base_out) / hstep
            de = (end - base_end)[:ns, chain] / ss[:, None] * defect_weight / hstep      # states x chain
            return blk, de
        R, C, V = [], [], []
        all_rows = np.arange(m)
        tasks, steps = [], []
        for i in range(nf):                       # the model's parameters: one simulation each
            zz = z.copy()
            hstep = eps * max(abs(z[i]), 1.0)
            if zz[i] + hstep > hi[i]:
                hstep = -hstep
            zz[i] += hstep
            th2, x02 = unpack(zz)          # a derived initial state moves with the parameters
            tasks.append((x02, th2))
            steps.append(hstep)
        for c in range(ns):                        # each initial-state component, every segment at once
            hstep = eps * max(float(np.max(np.abs(z[nf + c::ns]))), 1.0)
            x2 = x0.copy()
            x2[c] += hstep * ss[c]
            tasks.append((x2, th))
            steps.append(hstep)
        sims = pool.many(tasks)                    # independent: in parallel over the workers
        for i in range(nf):
            out, end = sims[i]
            blk, de = diffs(out, end, steps[i])
            R.append(all_rows)
            C.append(np.full(m, i))
            V.append(np.concatenate([blk.ravel(), de.T.ravel()]))
        rows = np.arange(nl)[:, None] * 3 * L + np.arange(3 * L)[None, :]
        drow = m_data + ns * np.arange(len(chain))
        for c in range(ns):
            hstep = steps[nf + c]
            out, end = sims[nf + c]
            blk, de = diffs(out, end, hstep)
            cols = nf + ns * np.arange(nl) + c
            R.append(rows.ravel())
            C.append(np.repeat(cols, 3 * L))
            V.append(blk.ravel())
            for cc in range(ns):                  # the end state's component cc against x0's component c
                R.append(drow + cc)
                C.append(cols[chain])
                V.append(de[cc])
            R.append(drow + c)                    # - x0 of the next segment
            C.append(nf + ns * nxt + c)
            V.append(np.full(len(chain), -defect_weight))
        vals = np.concatenate(V)
        vals[~np.isfinite(vals)] = 0.0          # a perturbed simulation that diverged says nothing here
        return coo_matrix((vals, (np.concatenate(R), np.concatenate(C))), shape=(m, len(z))).tocsr()
    pool = _Sims(seg.u, dt, fx, substeps, workers)
    try:
        res = least_squares(residuals, z0, jac=jacobian, bounds=(lo, hi), method="trf", tr_solver="lsmr",
                            x_scale="jac", max_nfev=max_nfev, verbose=0, xtol=xtol, ftol=ftol, gtol=gtol)
    finally:
        pool.close()
    th, x0_fit = unpack(res.x)
    # covariance s^2 (J^T J)^-1, its parameters' block: the inverse of the Schur complement
    # A - B D^-1 B^T of J^T J (D: the initial states' block, sparse) - the initial states' uncertainty
    # widens the parameters'
    import scipy.sparse
    from scipy.sparse.linalg import splu
    Jm = res.jac.tocsc() if hasattr(res.jac, "tocsc") else np.asarray(res.jac)
    dof = max(m - len(res.x), 1)
    s2 = 2.0 * res.cost / dof
    JTJ = (Jm.T @ Jm).tocsc()
    A = JTJ[:nf, :nf].toarray()
    Bm = JTJ[:nf, nf:].toarray()
    D = JTJ[nf:, nf:].tocsc()
    D = D + 1e-12 * float(abs(D).max()) * scipy.sparse.identity(D.shape[0], format="csc")
    try:
        info = A - Bm @ splu(D).solve(Bm.T)
        if not np.all(np.isfinite(info)):
            raise ValueError("non-finite information matrix")
        cp = np.linalg.pinv(info, rcond=1e-14) * s2
    except (ValueError, RuntimeError, np.linalg.LinAlgError):
        # the fit ended where the simulation is unstable: no interval can be given
        info = np.full((nf, nf), np.nan)
        cp = np.full((nf, nf), np.inf)
    se = {k: float(math.sqrt(max(cp[i, i], 0.0)) * s) for i, (k, s) in enumerate(zip(free, scale))}
    # identifiability: that information normalised to unit diagonal; small eigenvalues = directions
    # of parameter space the data cannot see
    dg = np.sqrt(np.maximum(np.diag(info), 1e-300))
    N = info / np.outer(dg, dg)
    if not np.all(np.isfinite(N)):
        N = np.eye(nf) * 0.0
    ev, evec = np.linalg.eigh(N)
    ev = np.maximum(ev, 0.0)
    cond = float(ev[-1] / ev[0]) if ev[0] > 0 else math.inf
    weak = []
    for i in range(nf):
        ratio = ev[i] / ev[-1] if ev[-1] > 0 else 0.0
        if ratio < 1e-4:
            comp = {k: round(float(evec[j, i]), 3) for j, k in enumerate(free) if abs(evec[j, i]) > 0.2}
            weak.append((float(ratio), comp))
    corr = {}
    sd = np.sqrt(np.maximum(np.diag(cp), 1e-300))
    R = cp / np.outer(sd, sd)
    for i in range(nf):
        for j in range(i + 1, nf):
            if abs(R[i, j]) > 0.9:
                corr[(free[i], free[j])] = float(R[i, j])
    at_bound = [k for k, v in zip(free, res.x[:nf]) if np.isclose(v, lo[free.index(k)], rtol=1e-6, atol=1e-12)
                or np.isclose(v, hi[free.index(k)], rtol=1e-6, atol=1e-12)]
    fr = res.fun[:m_data].reshape(nl, 3, L)
    rms = {"angle": float(np.sqrt(np.mean(fr[:, 0] ** 2)) * sigma[0]),
           "p1": float(np.sqrt(np.mean(fr[:, 1] ** 2)) * sigma[1]),
           "p2": float(np.sqrt(np.mean(fr[:, 2] ** 2)) * sigma[1])}
    stop = int(res.status)
    if log:
        log(f"output error: {res.nfev} evaluations, cost {res.cost:.4g}, stopped by {STOP.get(stop, stop)}"
            + ("" if stop > 0 else " - a warning: this stage's parameters are not a converged fit"))
    return OutputError({k: float(v) for k, v in th.items()}, se, float(res.cost), int(res.nfev), str(res.message),
                       float(s2), cond, weak, corr, at_bound, rms, nl,
                       {st: x0_fit[:, j].copy() for j, st in enumerate(seg.start)}, stop,
                       {"ftol": ftol, "xtol": xtol, "gtol": gtol, "max_nfev": max_nfev})


def nrmse_fit(y, yhat) -> float:
    """The fit figure 100 (1 - |y - yhat| / |y - mean(y)|) [%] (100 = exact; 0 = no better than the mean)."""
    y, yhat = np.asarray(y, float), np.asarray(yhat, float)
    den = float(np.linalg.norm(y - y.mean()))
    return 100.0 * (1.0 - float(np.linalg.norm(y - yhat)) / den) if den > 0 else math.nan


@dataclass
class Result:
    """What :func:`identify_eha` found: the estimates, their uncertainty, and how it got there."""
    theta: dict
    se: dict
    equation_error: EquationError
    stages: list             # OutputError per segment length
    sigma: tuple             # the measurement noise (angle [rad], pressure [Pa]) as estimated from the records
    free: tuple
    fixed: dict              # name -> value of what was not estimated
    weights: tuple = ()      # the last stage's residual scales (angle, pressure)
    units: dict = field(default_factory=dict)
    docs: dict = field(default_factory=dict)
    mechanics: OutputError | None = None     # the mechanics start (mechanics_start), None if not run
    tau1_profile: list = field(default_factory=list)     # its [(tau1, cost)]


# The friction knee's profile of the mechanics start (mechanics_start): tau1 on a doubling grid over the
# range a rig's Stribeck slope takes (0.01 rad/s to 0.0002 rad/s at the knee), the equation error's own too.
TAU1_GRID = (10.0, 20.0, 40.0, 80.0, 160.0, 320.0, 640.0, 1280.0)
PROFILE_BUDGET, PROFILE_NFEV = 15000, 30         # samples and evaluations per grid point (a ranking, not a fit)


def mechanics_start(recs: list, fx, theta: dict, sigma: tuple, free: tuple, L: int = 100, max_nfev: int = 100,
                    budget: int = 60000, window: int = 31, substeps: int = 0, log=None, ftol: float = FTOL, xtol: float = XTOL, gtol: float = GTOL,
                    workers: int = 1) -> tuple:
    """The start of the full output error for the mechanics' parameters (J, B, A_f, tau1, tau2, tau_g):
    :class:`MechanicsFixed` fitted to the angle, driven by the measured pressure difference.

    Its one non-convex direction is the friction knee tau1 (measured, issue 30: from the equation
    error's tau1 the fit went to J +650 %; from the truth's, to J +1.6 %).  So tau1 is **profiled**: for
    each tau1 of TAU1_GRID (and the equation error's), the other free mechanics parameters are fitted with
    tau1 held, on PROFILE_BUDGET samples for PROFILE_NFEV evaluations - enough to rank the grid points
    (their costs differed by 20x and more on the test plants) - and the best point's fit is refined with
    tau1 free on the full budget.  An option (``--mechanics-start``), not the default: measured on four
    plants of the Monte-Carlo study (docs/identification.md), it took one plant from J +48 % to +0.1 %
    and another from J +70 % to +18 %, but sent a third from +270 % to +690 % (the profile picked tau1
    -68 %: with a noisy pressure difference as the input, a large J filters the noise).  Returns (theta with the mechanics' estimates, the refined OutputError,
    the profile as [(tau1, cost)])."""
    mfree = tuple(k for k in MECH_PARAMS if k in free)
    if not mfree:
        return dict(theta), None, []
    mfx = MechanicsFixed(fx.prior)
    substeps = substeps or mfx.substeps
    mrecs = mechanics_records(recs)
    th0 = {k: theta[k] for k in MECH_PARAMS}
    th0.update(dead_band=0.0)
    profile = []
    if "tau1" in mfree:
        grid = sorted(set(TAU1_GRID) | {float(theta["tau1"])})
        inner = tuple(k for k in mfree if k != "tau1")
        best = None
        for t1 in grid:
            th = dict(th0, tau1=t1, tau2=min(th0["tau2"], 0.5 * t1))
            oe = output_error(mrecs, mfx, th, inner, sigma, L, window, substeps, max_nfev=PROFILE_NFEV,
                              budget=PROFILE_BUDGET, ftol=ftol, xtol=xtol, gtol=gtol, workers=workers)
            profile.append((t1, oe.cost))
            if log:
                log(f"  mechanics profile: tau1 {t1:g} s/rad -> cost {oe.cost:.4g}")
            if best is None or oe.cost < best.cost:
                best = oe
        th0 = {k: best.theta[k] for k in MECH_PARAMS}
        th0.update(dead_band=0.0)
    oe = output_error(mrecs, mfx, th0, mfree, sigma, L, window, substeps, max_nfev=max_nfev, budget=budget,
                      log=log, label="mechanics (the measured pressures drive it) ", ftol=ftol, xtol=xtol, gtol=gtol,
                      workers=workers)
    out = dict(theta)
    out.update({k: oe.theta[k] for k in mfree})
    if log:
        log("  mechanics on the measured pressures: " + ", ".join(f"{k} {out[k]:.4g}" for k in mfree)
            + f"; angle residual {oe.rms['angle'] / sigma[0]:.2f}x its noise")
    return out, oe, profile


def identify_eha(recs: list, prior, free: tuple = EHA_PARAMS, **kw) -> Result:
    """:func:`identify` for the EHA (2.9)-(2.14) with the prior set's geometry."""
    return identify(recs, EHAFixed(prior), free, **kw)


def identify(recs: list, fx, free: tuple | None = None, window: int = 31, stages: tuple = (10, 50, 100),
             substeps: int = 0, max_nfev: int = 100, budget: int = 60000, log=None, ftol: float = FTOL,
             xtol: float = XTOL, gtol: float = GTOL, workers: int = 1, mechanics: bool = False) -> Result:
    """Equation error, then output error over segments of growing length (each stage starts from the
    last one's parameters and initial states: short segments keep the first stage near the equation
    error's convex problem, long ones see the slow dynamics; Bock's multiple shooting is used the same
    way to widen the region of convergence).  ``fx``: the model (EHAFixed, ValveFixed)."""
    free = tuple(fx.params if free is None else free)
    substeps = substeps or fx.substeps
    for r in recs:
        if abs(r.dt - recs[0].dt) > 1e-12:
            raise ValueError(f"records of different sample periods ({r.name}: {r.dt}, {recs[0].name}: {recs[0].dt})")
    ee = fx.equation_error(recs, window)
    theta = dict(ee.theta)
    sig = noise_levels(recs)
    if log:
        log(f"equation error: torque rms {ee.torque_rms:.3g} N m, flow rms {ee.flow_rms:.3g} m^3/s; noise: angle "
            f"{sig[0]:.3g} rad, pressure {sig[1]:.3g} Pa")
    out, x0 = [], None
    noise = sig
    # a lag the equation error does not see beyond one sample is not fitted: the output error runs
    # without it (motor_tc = 0, the same arithmetic as without --motor-lag) and the lag is reported as
    # not identified.  (Fitted from there on
    # the full records of a drive without lag, the lag's column vanishes at zero and the search stalled
    # at a 0.2 ms lag with the inertia 13 % off.)
    held = tuple(k for k in free if k == "motor_tc" and ee.excitation.get(k, math.inf) <= 0.0)
    if held:
        theta["motor_tc"] = 0.0                 # none: the fit is the one without --motor-lag
        if log:
            log("the records show no drive lag beyond one sample (equation error): fitted without one")
    mech, profile = None, []
    if mechanics and isinstance(fx, EHAFixed) and not isinstance(fx, MechanicsFixed):
        theta, mech, profile = mechanics_start(recs, fx, theta, sig, free, max_nfev=max_nfev, budget=budget,
                                               window=window, substeps=substeps, log=log, ftol=ftol, xtol=xtol, gtol=gtol, workers=workers)
    for si, L in enumerate(stages):
        # the first of several stages holds the drive's lag at the equation error's: a 10-sample segment
        # cannot tell a lag from the chambers' stiffness (free there, the lag and beta_e x30 fitted the
        # records of a drive without lag, and the next stage's simulation diverged)
        f = tuple(k for k in free if k not in held and not (k == "motor_tc" and si == 0 and len(stages) > 1))
        oe = output_error(recs, fx, theta, f, sig, L, window, substeps, max_nfev=max_nfev, x0_init=x0,
                          budget=budget, log=log, label=f"stage {si + 1}/{len(stages)} (segments of {L}) ",
                          ftol=ftol, xtol=xtol, gtol=gtol, workers=workers)
        theta, x0 = dict(oe.theta), oe.x0
        out.append(oe)
        # the next stage weighs each channel by this one's residual (the maximum-likelihood weighting
        # of a Gaussian error of unknown level per channel), never below the measurement noise
        sig = (max(oe.rms["angle"], noise[0]), max(0.5 * (oe.rms["p1"] + oe.rms["p2"]), noise[1]))
        if log:
            log(f"  segments of {L} samples ({oe.n_segments}): " + ", ".join(f"{k} {theta[k]:.4g}" for k in free))
    last = out[-1]
    fixed = fx.fixed_values()
    fixed.update({k: theta[k] for k in fx.params if k not in free})
    se = dict(last.se, **{k: math.inf for k in held})           # not fitted: no interval
    return Result(theta, se, ee, out, noise, tuple(free), fixed, sig, dict(fx.units), dict(fx.docs), mech, profile)


# ----------------------------------------------------------------------------- the valve system
VALVE_PARAMS = ("J", "B", "tau_c", "tau_s", "beta_e", "C_t", "k_t", "P_s", "dead_band")
VALVE_UNITS = {"J": "kg m^2", "B": "N m s/rad", "tau_c": "N m", "tau_s": "N m", "beta_e": "Pa",
               "C_t": "m^3/(s Pa)", "k_t": "m^3/(s V Pa^0.5)", "P_s": "Pa", "dead_band": "V"}
VALVE_DOCS = {"J": "inertia of the actuator and load", "B": "viscous friction", "tau_c": "Coulomb friction",
              "tau_s": "Stribeck (static excess) friction", "beta_e": "effective bulk modulus",
              "C_t": "internal leakage", "k_t": "the valve's total load flow coefficient (2.5)",
              "P_s": "supply pressure", "dead_band": "the valve's dead band (overlap)"}
VALVE_BOUNDS = {"J": (1e-5, 1e3), "B": (0.0, 1e5), "tau_c": (0.0, 1e5), "tau_s": (0.0, 1e5), "beta_e": (1e7, 1e11),
                "C_t": (0.0, 1e-8), "k_t": (1e-12, 1e-4), "P_s": (1e5, 1e8), "dead_band": (0.0, 5.0)}


class ValveFixed:
    """The valve-controlled system's identification model (2.1)-(2.6) in the physical state
    (phi, phi', P_L): J phi'' = D_m P_L - tau_f(phi'), (V_t / 4 beta_e) P_L' = k_t w sqrt(P_s - sign(w) P_L)
    - D_m phi' - Q_i(P_L), with P1 = (P_s + P_L)/2, P2 = (P_s - P_L)/2 (V-6).  Fixed from the prior: the
    geometry D_m and V_t, the Stribeck velocity omega_s and the tanh slope c_f of the friction, the
    polynomial leakage C_0, C_2 of Table 5-1, the valve's +-10 V range."""
    kind = "valve"
    params, bounds, units, docs = VALVE_PARAMS, VALVE_BOUNDS, VALVE_UNITS, VALVE_DOCS
    n_states = 3
    n_free_states = 3
    lag = False
    substeps = 20           # (tau_c + tau_s) c_f / J ~ 3-4e4 1/s (Table 5-1): RK4 needs h < ~80 us
    state_scale = (1e-3, 1e-2, 1e5)

    def __init__(self, prior):
        from ehs_core.models.valve import VALVE_LIMIT
        p = prior
        self.prior = prior
        self.D_m, self.V_t, self.omega_s, self.c_f, self.C_0, self.C_2 = p.D_m, p.V_t, p.omega_s, p.c_f, p.C_0, p.C_2
        self.limit = VALVE_LIMIT

    def friction(self, v, th):
        return th["B"] * v + (th["tau_c"] + th["tau_s"] * np.exp(-np.abs(v) / self.omega_s)) * np.tanh(self.c_f * v)

    def rhs(self, x, w, th):
        phi, v, PL = x
        acc = (self.D_m * PL - self.friction(v, th)) / th["J"]
        arg = th["P_s"] - np.sign(w) * PL
        q = th["k_t"] * w * np.sqrt(np.maximum(arg, 0.0))
        leak = th["C_t"] * PL + self.C_0 * PL * np.abs(PL) + self.C_2 * np.sign(PL)
        dPL = 4.0 * th["beta_e"] / self.V_t * (q - self.D_m * v - leak)
        return v, acc, dPL

    def outputs(self, x, th):
        return x[0], 0.5 * (th["P_s"] + x[2]), 0.5 * (th["P_s"] - x[2])

    def x0_from(self, s, a: int) -> tuple:
        return (s.phi[a], s.v[a], s.p1[a] - s.p2[a])

    def derived_x0(self, th: dict, recs: list, starts: list):
        return None

    def fixed_values(self) -> dict:
        p = self.prior
        return {"D_m": p.D_m, "V_t": p.V_t, "omega_s": p.omega_s, "c_f": p.c_f, "C_0": p.C_0, "C_2": p.C_2,
                "limit": self.limit}

    def prior_theta(self, load: tuple) -> dict:
        p = self.prior
        return {"J": p.J, "B": p.B, "tau_c": p.tau_c, "tau_s": p.tau_s, "beta_e": p.beta_e, "C_t": p.C_t,
                "k_t": p.k_t, "P_s": p.P_s, "dead_band": 0.0}

    def param_set_values(self, theta: dict, load: tuple) -> dict:
        p = self.prior
        vals = {f: float(getattr(p, f)) for f in ("J", "B", "D_m", "beta_e", "C_t", "k_t", "P_s", "V_t", "tau_c",
                                                  "tau_s", "omega_s", "c_f", "C_0", "C_2")}
        vals.update({k: float(theta[k]) for k in ("J", "B", "beta_e", "C_t", "k_t", "P_s", "tau_c", "tau_s")})
        return vals

    def plant_overrides(self, vals: dict, load: tuple) -> dict:
        return dict(vals)

    def equation_error(self, recs: list, window: int) -> EquationError:
        """The torque balance J phi'' + B phi' + tau_c tanh(c_f phi') + tau_s e^(-|phi'|/omega_s) tanh(c_f phi')
        = D_m P_L (linear in J, B, tau_c, tau_s) and the continuity
        D_m phi' = k_t w sqrt(P_s - sign(w) P_L) - C_t P_L - (V_t/4) P_L' / beta_e - C_0 P_L|P_L| - C_2 sign P_L
        (linear in k_t, C_t, 1/beta_e for a given dead band, searched on a grid; P_s is the mean of P1 + P2)."""
        S = [smooth(r, window) for r in recs]
        cut = window

        def cat(f):
            return np.concatenate([f(s)[cut:-cut] for s in S])
        acc, v = cat(lambda s: s.acc), cat(lambda s: s.v)
        PL = cat(lambda s: s.p1 - s.p2)
        dPL = cat(lambda s: s.dp1 - s.dp2)
        Ps = float(np.mean(np.concatenate([r.p1 + r.p2 for r in recs])))
        th_t = np.tanh(self.c_f * v)
        A = np.column_stack([acc, v, th_t, np.exp(-np.abs(v) / self.omega_s) * th_t])
        y = self.D_m * PL
        sol, *_ = np.linalg.lstsq(A, y, rcond=None)
        t_rms = float(np.sqrt(np.mean((A @ sol - y) ** 2)))
        rse_t = _rel_se(A, y, sol)
        J, B, tc, ts = sol
        leak_poly = self.C_0 * PL * np.abs(PL) + self.C_2 * np.sign(PL)
        best = None
        yy = self.D_m * v + leak_poly
        for b in np.linspace(0.0, 0.3 * self.limit, 61):
            w = _smoothed_drive(recs, b, self.limit, window, cut)
            g = w * np.sqrt(np.maximum(Ps - np.sign(w) * PL, 0.0))
            Af = np.column_stack([g, -PL, -0.25 * self.V_t * dPL])
            fs, *_ = np.linalg.lstsq(Af, yy, rcond=None)
            res = float(np.sqrt(np.mean((Af @ fs - yy) ** 2)))
            if best is None or res < best[0]:
                best = (res, b, fs, Af)
        f_rms, b, (kt, Ct, inv_beta), Af = best
        rse_f = _rel_se(Af, yy, np.array([kt, Ct, inv_beta]))
        snr_acc = _acc_snr(recs, acc, window)
        crossing = _crossing(recs, b, self.limit, cut)
        p = self.prior
        # a friction term the regression puts at or below zero starts from the prior's (a start on the
        # bound 0 has sent the output error off to a stiff corner)
        theta = {"J": J, "B": B, "tau_c": tc if tc > 0.0 else p.tau_c, "tau_s": ts if ts > 0.0 else p.tau_s,
                 "beta_e": 1.0 / inv_beta if inv_beta > 0 else p.beta_e, "C_t": max(Ct, 0.0), "k_t": kt, "P_s": Ps,
                 "dead_band": b}
        for k, fallback in (("J", p.J), ("B", p.B), ("k_t", p.k_t)):
            lo, hi = VALVE_BOUNDS[k]
            if not lo < theta[k] < hi:
                theta[k] = fallback
        exc = {"J": min(0.1 / rse_t[0], snr_acc / 10.0), "B": 0.1 / rse_t[1], "tau_c": 0.1 / rse_t[2],
               "tau_s": 0.1 / rse_t[3], "k_t": 0.1 / rse_f[0], "C_t": 0.1 / rse_f[1], "beta_e": 0.1 / rse_f[2],
               "P_s": math.inf, "dead_band": 20.0 * crossing}
        return EquationError({k: float(v) for k, v in theta.items()}, t_rms, f_rms,
                             {"dead_band": (0.0, 0.3 * self.limit, 61)}, {k: float(min(v, 1e6)) for k, v in exc.items()})


MODELS = {"eha": EHAFixed, "valve": ValveFixed}
LAG_MODELS = {"eha": EHALagFixed}           # --motor-lag
