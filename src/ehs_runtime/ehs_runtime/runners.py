"""The offline runners: a scenario's closed loop with plain function calls (no ROS, no clock).

* :func:`run_offline` - the sampled semantics: the controller at dt with a zero-order hold,
  exactly what the ROS graph computes (the lockstep graph is checked against it, command for
  command);
* :func:`run_continuous` - the continuous semantics: plant, observer and controller
  integrated as one ODE, as the thesis's Simulink models with a fixed-step RK4;
* :func:`run_hold` - a diagnostic semantics between the two: the controller sampled with its
  zero-order hold, plant and observer integrated together as one ODE (the observer exact), so
  the effect of the hold alone is seen (docs/sampled.md);
* :func:`run` - a scenario in its own (or the given) semantics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ehs_core.integrators import rk4, rk4_array
from ehs_core.params import ConfigError
from ehs_core.signals import Measurement

from .plant import PlantSimulator
from .scenario import Scenario
from .stack import ControlStack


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
    p1: list = field(default_factory=list)      # the measured chamber pressures (what the bench's bags hold)
    p2: list = field(default_factory=list)

    @classmethod
    def empty(cls):
        return cls(*[[] for _ in range(15)])

    def add(self, t: float, k: int, r: float, y: float, truth, u: float, c, safe: bool, est) -> None:
        """One sample: time, reference, measured angle, the plant's truth, the applied input u, the
        command c (raw value, saturation), whether it was the safe value, and the estimate."""
        self.t.append(t); self.k.append(k); self.r.append(r); self.y.append(y)
        self.e.append(truth.x1 - r); self.u.append(u); self.u_raw.append(c.u_raw)
        self.saturated.append(c.saturated); self.safe.append(safe)
        self.x2.append(truth.x2); self.d1.append(truth.d1); self.d2.append(truth.d2)
        self.est_x2.append(est.state("x2")); self.est_d1.append(est.d1); self.est_d2.append(est.d2)

    def add_pressures(self, m) -> None:
        self.p1.append(m.p1); self.p2.append(m.p2)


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
        log.add(m.t, m.k, out.reference.r, m.angle, tr, c.u, c, c.safe, est)
        log.add_pressures(m)
        if m.k < n:
            plant.advance(c.u)
    return log


def run_continuous(scn: Scenario) -> RunLog:
    """The "continuous" semantics: plant, observer and controller integrated as one ODE.

    This is what a Simulink model of continuous blocks with a fixed-step RK4 solver
    computes, and where the thesis's tables come from: at every RK4 stage the
    measurement is the plant's output (ideal sensors), the observer's estimate is its
    output map, and the controller is evaluated anew (no zero-order hold).  Requires a
    controller with a declared continuous-time form (``continuous_form`` ``static`` or
    ``ode``); an observer without one (``continuous`` false) is stepped at the sample rate.
    """
    plant = PlantSimulator(scn.plant)
    stack = ControlStack(scn.controller)
    ctrl, obs, traj = stack.controller, stack.observers[0], stack.trajectory
    if ctrl.continuous_form == "none":
        raise ConfigError("run.semantics", f"controller '{scn.controller.controller_type}' has discrete internal "
                                           "state; run it in the sampled semantics")
    code = ctrl.continuous_form == "ode"                # controller with its own ODE states
    if scn.plant.sensors.encoder.enabled or scn.plant.sensors.pressure.enabled:
        raise ConfigError("run.semantics", "the continuous semantics uses ideal sensors; disable sensors.*")
    ode_obs = obs.continuous
    fb = obs.feedback if obs.adapted_by_controller else None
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
        c = ctrl.c_output(traj(t), m, est, cz, dt) if code else ctrl.step(traj(t), m, est, 0.0)   # dt = 0: the continuous-time law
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
        log.add(t, k, r.r, m.angle, tr, u, c, False, est)
        log.add_pressures(m)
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


def run_hold(scn: Scenario) -> RunLog:
    """The controller's ``step`` at each sample with the command held over the sample (as sampled),
    the plant and an ODE observer integrated together with RK4 at the plant's sub-steps (as
    continuous): the observer sees the plant's exact outputs, not an interpolation, and is
    integrated as accurately as the plant.  Ideal sensors; an observer without a continuous form
    is stepped at the samples."""
    plant = PlantSimulator(scn.plant)
    stack = ControlStack(scn.controller)
    ctrl, obs, traj = stack.controller, stack.observers[0], stack.trajectory
    if scn.plant.sensors.encoder.enabled or scn.plant.sensors.pressure.enabled:
        raise ConfigError("run.semantics", "the hold semantics uses ideal sensors; disable sensors.*")
    nom, lim, dt, n = stack.model, stack.limits, scn.plant.run.dt, scn.plant.run.n_samples
    ode = obs.continuous

    def y(x):
        angle, p1, p2 = plant.model.outputs(x)
        return angle, p1, p2, nom.x3_from_pressures(p1, p2)

    a, p1, p2, y3 = y(plant.x)
    z = obs.initial(a, y3) if ode else ()
    vec = isinstance(z, np.ndarray)                 # vector states (Ch. 5 NN weights): numpy RK4
    z = z if vec else tuple(z)
    nx = len(plant.x)
    u = stack.safe_value
    log = RunLog.empty()
    for k in range(n + 1):
        t = k * dt
        a, p1, p2, y3 = y(plant.x)
        m = Measurement(k=k, t=t, angle=a, p1=p1, p2=p2)
        r = traj(t)
        est = obs.output(z, a, y3, u) if ode else obs.step(m, u, dt)
        c = ctrl.step(r, m, est, dt)
        u = lim.clip(c.u)[0] if math.isfinite(c.u) else stack.safe_value
        if obs.adapted_by_controller:
            obs.feedback(c)
        tr = plant.truth()
        log.add(t, k, r.r, a, tr, u, c, False, est)
        log.add_pressures(m)
        if k == n:
            break
        plant.u = u
        f = plant._rhs(u)

        def F(tau, X, f=f, u=u):
            x = tuple(X[:nx])
            if not ode:
                return tuple(f(tau, x))
            aa, _, _, yy3 = y(x)
            if vec:
                return np.concatenate((f(tau, x), obs.rhs(X[nx:], aa, yy3, u)))
            return tuple(f(tau, x)) + tuple(obs.rhs(X[nx:], aa, yy3, u))

        if vec:
            X = rk4_array(F, t, np.concatenate((plant.x, z)), dt, scn.plant.plant.substeps)
            plant.x, z = tuple(float(v) for v in X[:nx]), X[nx:]
        else:
            X = rk4(F, t, tuple(plant.x) + tuple(z), dt, scn.plant.plant.substeps)
            plant.x, z = X[:nx], X[nx:]
        plant.k, plant.t = k + 1, (k + 1) * dt
    return log


def run(scn: Scenario, semantics: str | None = None) -> RunLog:
    """Run ``scn`` offline in its (or the given) semantics."""
    sem = semantics or scn.plant.run.semantics
    if sem == "hold":
        return run_hold(scn)
    return run_continuous(scn) if sem == "continuous" else run_offline(scn)
