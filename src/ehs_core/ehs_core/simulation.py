"""The sampled closed loop, ROS-free: the plant simulator, the control stack and the
offline batch runner.

The ROS nodes call exactly these objects (the plant node :class:`PlantSimulator`,
the controller node :class:`ControlStack`), so a lockstep run over topics and
:func:`run_offline` produce the same numbers.

Timing of one sample k (zero-order hold, the "sampled" semantics):

1. the plant reports ``y_k = measure()`` at t_k (sensor model applied);
2. the stack validates ``y_k``, steps the observer(s) over [t_{k-1}, t_k] with the
   command u_{k-1} that was held there, evaluates the reference at t_k and calls
   ``controller.step(reference, y_k, estimate, dt)``, which yields u_k;
3. the plant holds u_k (saturated to the actuator limit) and integrates with RK4
   to t_{k+1} in ``substeps`` steps.
"""
from __future__ import annotations

import math

import numpy as np
from dataclasses import dataclass

from .config import ControllerNodeConfig, PlantNodeConfig, Scenario
from .disturbances import Disturbance
from .integrators import rk4, rk4_array
from .registry import CONTROLLERS, OBSERVERS
from .safety import SensorGuard
from .sensors import SensorModel
from .signals import NO_ESTIMATE, Command, Estimate, Limits, Measurement, PlantTruth, Reference, safe_command
from .trajectories import make_trajectory


class PlantSimulator:
    """The "true" plant: model with the true parameter set, disturbances, sensors."""

    def __init__(self, cfg: PlantNodeConfig):
        self.cfg = cfg
        self.model = cfg.true.model            # true parameters
        self.nominal = cfg.nominal.model       # nominal parameters (for ground-truth d1/d2)
        self.dist = Disturbance(cfg.disturbance)
        self.sensors = SensorModel(cfg.sensors)
        self.dt = cfg.run.dt
        self.substeps = cfg.plant.substeps
        lim = cfg.input_limit
        self.limits = Limits(-lim, lim)
        self.reset()

    def reset(self):
        p = self.cfg.plant
        self.k = 0
        self.t = 0.0
        self.x = tuple(self.model.initial_state(p.initial_angle, p_mean=p.initial_p_mean))
        self.u = 0.0
        self.sensors = SensorModel(self.cfg.sensors)

    def _rhs(self, u: float):
        """x' = f(t, x) for the held input ``u``, disturbances included."""
        deriv = self.model.derivatives
        D1, D2, TAU = self.dist.d1, self.dist.d2, self.dist.tau
        if self.model.kind == "eha":
            return lambda t, x: deriv(t, x, u, D1(t), D2(t), TAU(t))
        return lambda t, x: deriv(t, x, u, D1(t), D2(t))

    def _f(self, t, x):
        return self._rhs(self.u)(t, x)

    def measure(self) -> Measurement:
        angle, p1, p2 = self.model.outputs(self.x)
        return self.sensors.measure(self.k, self.t, angle, p1, p2)

    def truth(self) -> PlantTruth:
        """True states and the true lumped disturbances of (2.6)/(2.15) w.r.t. the nominal model."""
        x = self.x
        xd = self._f(self.t, x)
        angle, p1, p2 = self.model.outputs(x)
        nom = self.nominal
        x1, x2 = x[0], x[1]
        x3 = nom.x3_from_pressures(p1, p2)
        dx3 = nom.x3_from_pressures(1.0, 0.0) * self.model.load_pressure_rate(x, xd)
        d1 = xd[1] - x3 - nom.f_mech(x1, x2)
        d2 = dx3 - nom.f_press(x1, x2, x3) - nom.g_in(x1, x3, self.u) * self.u
        return PlantTruth(k=self.k, t=self.t, model=self.model.kind, state_names=self.model.state_names,
                          states=tuple(x), x1=x1, x2=x2, x3=x3, d1=d1, d2=d2, u=self.u, p1=p1, p2=p2)

    def advance(self, u: float) -> None:
        """Hold ``u`` (saturated) over [t_k, t_k+1] and integrate."""
        if not math.isfinite(u):
            u = 0.0           # never integrate a NaN input; the controller side reports it
        self.u, _ = self.limits.clip(u)
        self.x = rk4(self._rhs(self.u), self.t, self.x, self.dt, self.substeps)
        if hasattr(self.model, "after_step"):
            self.x = self.model.after_step(self.x, self.u)
        self.k += 1
        self.t = self.k * self.dt          # no accumulated round-off in the time base


@dataclass(frozen=True)
class StackOutput:
    command: Command
    reference: Reference
    estimates: tuple          # one Estimate per observer (active one first)


class ControlStack:
    """Guard -> observer(s) -> controller -> saturation, for one sample at a time."""

    def __init__(self, cfg: ControllerNodeConfig, shadow_observers: tuple = ()):
        self.cfg = cfg
        self.model = cfg.nominal.model
        self.trajectory = make_trajectory(cfg.trajectory)
        self.guard = SensorGuard(cfg.guard)
        lim = cfg.output_limit
        self.limits = Limits(-lim, lim)
        self.safe_value = cfg.output.safe_value
        self.dt = cfg.run.dt
        ccls = CONTROLLERS.resolve(cfg.controller_type)
        self.controller = ccls(cfg.controller_params, self.model, self.limits)
        need = getattr(ccls, "requires_observer", None)
        if need and cfg.observer_type not in need:
            from .params import ConfigError
            raise ConfigError("observer.type", f"controller '{cfg.controller_type}' needs observer "
                                               f"{' or '.join(need)}; got '{cfg.observer_type}'")
        ocls = OBSERVERS.resolve(cfg.observer_type)
        self.observers = [ocls(cfg.observer_params, self.model)] + list(shadow_observers)
        # observers adapted by the controller's signals (Ch. 5 NN-DOB) get every command back
        self.feedback = [o.feedback for o in self.observers if hasattr(o, "feedback")]
        self.reset()

    def reset(self):
        self.guard.reset()
        self.controller.reset()
        for o in self.observers:
            o.reset()
        self.u_prev = self.safe_value
        self.t_prev: float | None = None
        self.last: StackOutput | None = None

    def set_controller_params(self, params) -> None:
        """Apply new (validated) gains; called between two ticks."""
        self.controller.set_params(params)

    def step(self, m: Measurement, age: float | None = None) -> StackOutput:
        """One sample.  ``m.t`` is the run time (0 at the first sample); ``age`` the sample's
        age on arrival, for the real-time staleness check."""
        ref = self.trajectory(m.t) if math.isfinite(m.t) else Reference(m.t, math.nan)
        reason = self.guard.check(m, age)
        e1 = (m.angle - ref.r) if math.isfinite(m.angle) else math.nan
        if reason:
            cmd = safe_command(self.safe_value, e1, reason)
            out = StackOutput(cmd, ref, tuple(NO_ESTIMATE for _ in self.observers))
            for fb in self.feedback:
                fb(cmd)
            self.u_prev = cmd.u
            self.last = out
            return out
        dt = self.dt if self.t_prev is None else (m.t - self.t_prev)
        self.t_prev = m.t
        estimates = tuple(o.step(m, self.u_prev, dt) for o in self.observers)
        est: Estimate = estimates[0]
        cmd = self.controller.step(ref, m, est, dt)
        if not math.isfinite(cmd.u) or not math.isfinite(cmd.u_raw):
            cmd = safe_command(self.safe_value, e1, f"sample {m.k}: controller output is not finite ({cmd.u_raw})")
            if self.cfg.guard.latch:
                self.guard.latched = cmd.reason
        else:
            u, sat = self.limits.clip(cmd.u)
            if u != cmd.u:
                cmd = Command(u, cmd.u_raw, True, cmd.e1, cmd.virtual_names, cmd.virtual)
        for fb in self.feedback:
            fb(cmd)
        self.u_prev = cmd.u
        out = StackOutput(cmd, ref, estimates)
        self.last = out
        return out


@dataclass
class RunLog:
    """Columns of a run, one row per sample."""
    t: list
    k: list
    r: list
    y: list
    e: list
    u: list
    u_raw: list
    saturated: list
    safe: list
    x2: list
    d1: list
    d2: list
    est_x2: list
    est_d1: list
    est_d2: list

    @classmethod
    def empty(cls):
        return cls(*[[] for _ in range(15)])


def run_offline(scn: Scenario, shadow_observers: tuple = ()) -> RunLog:
    """The closed loop of ``scn`` with plain function calls (the batch reference)."""
    plant = PlantSimulator(scn.plant)
    stack = ControlStack(scn.controller, shadow_observers)
    log = RunLog.empty()
    n = scn.plant.run.n_samples
    for _ in range(n + 1):
        m = plant.measure()
        tr = plant.truth()
        out = stack.step(m)
        c = out.command
        est = out.estimates[0]
        log.t.append(m.t); log.k.append(m.k); log.r.append(out.reference.r); log.y.append(m.angle)
        log.e.append(tr.x1 - out.reference.r); log.u.append(c.u); log.u_raw.append(c.u_raw)
        log.saturated.append(c.saturated); log.safe.append(c.safe)
        log.x2.append(tr.x2); log.d1.append(tr.d1); log.d2.append(tr.d2)
        log.est_x2.append(est.state("x2")); log.est_d1.append(est.d1); log.est_d2.append(est.d2)
        if m.k < n:
            plant.advance(c.u)
    return log


def run_continuous(scn: Scenario) -> RunLog:
    """The "continuous" semantics: plant, observer and controller integrated as one ODE.

    This is what a Simulink model of continuous blocks with a fixed-step RK4 solver
    computes, and where the thesis's tables come from: at every RK4 stage the
    measurement is the plant's output (ideal sensors), the observer's estimate is its
    output map, and the controller is evaluated anew (no zero-order hold).  Requires a
    controller without internal discrete state (``continuous_ok``) and an ODE observer.
    """
    from .params import ConfigError
    plant = PlantSimulator(scn.plant)
    stack = ControlStack(scn.controller)
    ctrl, obs, traj = stack.controller, stack.observers[0], stack.trajectory
    code = getattr(ctrl, "continuous_ode", False)       # controller with its own ODE states
    if not code and not getattr(ctrl, "continuous_ok", False):
        raise ConfigError("run.semantics", f"controller '{scn.controller.controller_type}' has discrete internal "
                                           "state; run it in the sampled semantics")
    if scn.plant.sensors.encoder.enabled or scn.plant.sensors.pressure.enabled:
        raise ConfigError("run.semantics", "the continuous semantics uses ideal sensors; disable sensors.*")
    ode_obs = hasattr(obs, "rhs")
    fb = getattr(obs, "feedback", None)
    nom = stack.model
    lim = stack.limits
    dt = scn.plant.run.dt
    n = scn.plant.run.n_samples

    def sig(x, t, k):
        angle, p1, p2 = plant.model.outputs(x)
        m = Measurement(k=k, t=t, angle=angle, p1=p1, p2=p2)
        return m, angle, nom.x3_from_pressures(p1, p2)

    def control(t, x, z, k, u_hint, cz=()):
        m, y1, y3 = sig(x, t, k)
        est = obs.output(z, y1, y3, u_hint) if ode_obs else obs.step(m, u_hint, dt)
        c = ctrl.c_output(traj(t), m, est, cz, dt) if code else ctrl.step(traj(t), m, est, dt)
        u = lim.clip(c.u)[0] if math.isfinite(c.u) else 0.0
        if fb is not None:
            fb(c)                # sigma of this stage drives the adaptation laws (Ch. 5)
        return m, y1, y3, est, c, u

    m0, y1, y3 = sig(plant.x, 0.0, 0)
    z = obs.initial(y1, y3) if ode_obs else ()
    array = isinstance(z, np.ndarray)    # observers with a vector state (Ch. 5 NN weights)
    z = z if array else tuple(z)
    est0 = obs.output(z, y1, y3, 0.0) if ode_obs else obs.step(m0, 0.0, dt)
    cz = tuple(ctrl.c_initial(traj(0.0), m0, est0, dt)) if code else ()
    nx, nz = len(plant.x), len(z)
    u_last = 0.0
    log = RunLog.empty()
    for k in range(n + 1):
        t = k * dt
        m, y1, y3, est, c, u = control(t, plant.x, z, k, u_last, cz)
        plant.u = u
        tr = plant.truth()
        r = traj(t)
        log.t.append(t); log.k.append(k); log.r.append(r.r); log.y.append(m.angle)
        log.e.append(tr.x1 - r.r); log.u.append(u); log.u_raw.append(c.u_raw)
        log.saturated.append(c.saturated); log.safe.append(False)
        log.x2.append(tr.x2); log.d1.append(tr.d1); log.d2.append(tr.d2)
        log.est_x2.append(est.state("x2")); log.est_d1.append(est.d1); log.est_d2.append(est.d2)
        if k == n:
            break
        hint = [u]

        def F(tau, X):
            x, zz, cc = X[:nx], X[nx:nx + nz], X[nx + nz:]
            mm, yy1, yy3, ee, c_, uu = control(tau, x, zz, k, hint[0], cc)
            hint[0] = uu
            dx = plant._rhs(uu)(tau, x)
            dz = obs.rhs(zz, yy1, yy3, uu) if ode_obs else ()
            dc = ctrl.c_rhs(traj(tau), mm, ee, cc, c_, dt) if code else ()
            if array:
                return np.concatenate((dx, dz, dc))
            return tuple(dx) + tuple(dz) + tuple(dc)

        if array:
            X = rk4_array(F, t, np.concatenate((plant.x, z, cz)), dt, scn.plant.plant.substeps)
            plant.x, z, cz = tuple(float(v) for v in X[:nx]), X[nx:nx + nz], tuple(X[nx + nz:])
        else:
            X = rk4(F, t, tuple(plant.x) + tuple(z) + tuple(cz), dt, scn.plant.plant.substeps)
            plant.x, z, cz = X[:nx], X[nx:nx + nz], X[nx + nz:]
        plant.k = k + 1
        plant.t = (k + 1) * dt
        u_last = hint[0]
    return log


def run(scn: Scenario, semantics: str | None = None) -> RunLog:
    """Run ``scn`` offline in its (or the given) semantics."""
    sem = semantics or scn.plant.run.semantics
    return run_continuous(scn) if sem == "continuous" else run_offline(scn)
