"""The simulated ("true") plant: a registered plant model with the true parameter set,
injected disturbances and sensor models, advanced one sample at a time.

The plant node, the composed real-time loop, the bench emulator and the offline runners all
step this one class, so they simulate the same plant to the bit.

Timing of sample k (zero-order hold): ``measure()`` reports y_k at t_k (sensor models
applied); ``advance(u_k)`` holds u_k (saturated to the actuator limit) and integrates with
RK4 to t_{k+1} in ``substeps`` steps.
"""
from __future__ import annotations

import math

from ehs_core.deadzone import dead_zone
from ehs_core.disturbances import Disturbance
from ehs_core.integrators import rk4
from ehs_core.schema import PlantConfig
from ehs_core.sensors import SensorModel
from ehs_core.signals import Limits, Measurement, PlantTruth


class PlantSimulator:
    """The true plant: model with the true parameter set, disturbances, sensors."""

    def __init__(self, cfg: PlantConfig):
        self.cfg = cfg
        self._configure(cfg)
        self.reset()

    def _configure(self, cfg: PlantConfig) -> None:
        self.model = cfg.true.model            # true parameters
        self.nominal = cfg.nominal.model       # nominal parameters (for ground-truth d1/d2)
        self.dist = Disturbance(cfg.disturbance)
        self.dt = cfg.run.dt
        self.substeps = cfg.plant.substeps
        lim = cfg.input_limit
        self.limits = Limits(-lim, lim)
        ps = cfg.plant                    # the drive's dead zone, drifting linearly over the run (issue 19)
        self.db0 = ps.dead_band
        self.db_rate = ((ps.dead_band_end - ps.dead_band) / cfg.run.duration
                        if ps.dead_band_end >= 0.0 and cfg.run.duration > 0 else 0.0)

    def reset(self):
        p = self.cfg.plant
        self.k = 0
        self.t = 0.0
        self.x = self.x0 = tuple(self.model.initial_state(p.initial_angle, p_mean=p.initial_p_mean))
        self.u = 0.0
        self.sensors = SensorModel(self.cfg.sensors)
        self._measured = None

    def apply(self, cfg: PlantConfig) -> None:
        """A new (validated) configuration, from the next sample on: the true parameters,
        disturbances, sub-steps, input limit and sensor noise take effect; the state, the
        sample counter and the noise sequence continue.  Structural fields (read-only ROS
        parameters: model type, parameter set, dt, seeds) are the same by construction."""
        self.cfg = cfg
        self._configure(cfg)
        self.sensors.p = cfg.sensors

    def _rhs(self, u: float):
        """x' = f(t, x) for the held input ``u``, disturbances included."""
        deriv = self.model.derivatives
        D1, D2, TAU = self.dist.d1, self.dist.d2, self.dist.tau
        if self.dist.params.tau.amplitude == 0.0:
            return lambda t, x: deriv(t, x, u, D1(t), D2(t))
        return lambda t, x: deriv(t, x, u, D1(t), D2(t), TAU(t))

    def _delivered(self, u: float) -> float:
        """What the drive delivers of the command ``u`` now (its dead band, drifting or not, applied)."""
        if self.db0 > 0.0 or self.db_rate:
            return dead_zone(u, max(self.db0 + self.db_rate * self.t, 0.0))
        return u

    def _f(self, t, x):
        # the plant's own derivative: with the input the drive delivers of the held command (issue 31: it
        # was the command, so the true d2 of a drive with a dead band left out the dead band's share).  The
        # command is self.u, whoever set it (advance, or a continuous-time runner)
        return self._rhs(self._delivered(self.u))(t, x)

    def measure(self) -> Measurement:
        """The sensor sample at t_k.  Measured once per sample: a second call (a lockstep resend)
        returns the same sample and draws no new sensor noise."""
        m = self._measured
        if m is None or m.k != self.k:
            angle, p1, p2 = self.model.outputs(self.x)
            m = self._measured = self.sensors.measure(self.k, self.t, angle, p1, p2)
        return m

    def truth(self) -> PlantTruth:
        """True states and the true lumped disturbances of (2.6)/(2.15) w.r.t. the nominal model, for the
        command ``u`` the plant was given: the true derivative is the plant's with what its drive delivers of
        it, the nominal input term g(u) u the command's - so a drive's dead band is part of the true
        d2, as it is of what an observer of the nominal model estimates (docs/deadzone.md)."""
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
        w = self._delivered(self.u)                                              # what the drive delivers
        self.x = rk4(self._rhs(w), self.t, self.x, self.dt, self.substeps)
        self.k += 1
        self.t = self.k * self.dt          # no accumulated round-off in the time base
