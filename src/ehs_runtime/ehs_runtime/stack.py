"""The control stack: guard -> observer(s) -> controller -> saturation, one sample at a time.

The controller node, the composed real-time loop and the offline runners step this one class,
so a lockstep run over topics and an offline run compute the same commands, bit for bit.

For sample k the stack validates y_k (:class:`~ehs_core.safety.SensorGuard`), steps the
observer(s) over [t_{k-1}, t_k] with the command u_{k-1} that was held there, evaluates the
reference at t_k, calls ``controller.step(reference, y_k, estimate, dt)`` and saturates: u_k.
A rejected sample, or an output that is not finite, gives the safe value with the reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ehs_core.deadzone import DeadZoneCompensator, FlowDeadBand
from ehs_core.excitation import Excitation
from ehs_core.registry import CONTROLLERS, OBSERVERS
from ehs_core.safety import SensorGuard
from ehs_core.schema import ControllerConfig
from ehs_core.signals import NO_ESTIMATE, Command, Estimate, Limits, Measurement, Reference, safe_command
from ehs_core.trajectories import make_trajectory


@dataclass(frozen=True)
class StackOutput:
    command: Command
    reference: Reference
    estimates: tuple          # one Estimate per observer (active one first)


class ControlStack:
    """Guard -> observer(s) -> controller -> saturation, for one sample at a time."""

    def __init__(self, cfg: ControllerConfig, shadow_observers: tuple = ()):
        self.cfg = cfg
        self.model = cfg.nominal.model
        self.trajectory = make_trajectory(cfg.trajectory)
        lim = cfg.output_limit
        self.limits = Limits(-lim, lim)
        self.safe_value = cfg.output.safe_value
        self.dt = cfg.run.dt
        self.controller = CONTROLLERS.resolve(cfg.controller_type)(cfg.controller_params, self.model, self.limits)
        ocls = OBSERVERS.resolve(cfg.observer_type)
        self.observers = [ocls(cfg.observer_params, self.model)] + list(shadow_observers)
        # every field an algorithm reads is checked: the pressures whenever one of them uses them
        needs = self.controller.uses_pressures or self.observers[0].uses_pressures
        self.guard = SensorGuard(cfg.guard, self.model.angle_range, needs)
        # observers adapted by the controller's signals (Ch. 5 NN-DOB) get every command back
        self.adapted = [o for o in self.observers if o.adapted_by_controller]
        self.held = ""            # why the actuator is stopped ('' while it runs); reset() keeps it
        o = cfg.output
        est = None
        if o.dead_zone == "adaptive" and self.model.kind != "eha":
            from ehs_core.params import ConfigError
            raise ConfigError("output.dead_zone", f"adaptive estimates the pump drive's dead band from the EHA's "
                                                  f"chamber flows; the model is '{self.model.kind}' (use fixed)")
        if o.dead_zone == "adaptive":
            est = FlowDeadBand(self.model.params, o.dead_band, o.adapt_time, o.adapt_max or 0.5 * lim,
                               o.dead_zone_smoothing)
        self.dz = DeadZoneCompensator(o.dead_zone, o.dead_band, o.dead_zone_smoothing, est)
        # closed-loop identification: a signal of the run time added to the command (ehs_core.excitation)
        self.excitation = Excitation(cfg.excitation)
        self.reset()

    def reset(self):
        self.guard.reset()
        self.controller.reset()
        for o in self.observers:
            o.reset()
        self.dz.reset()
        self.u_prev = self.safe_value
        self.t_prev: float | None = None
        self.last: StackOutput | None = None

    def hold(self, reason: str) -> None:
        """The actuator has stopped (its node says why): output the safe value and step neither the
        observers nor the controller - their integrators and adaptation freeze instead of winding up
        against an actuator that does not move.  The guard still checks every sample."""
        self.held = reason

    def release(self) -> None:
        """The actuator runs again: observers and controller continue from their frozen states, the
        first interval counted as one period."""
        if self.held:
            self.held = ""
            self.t_prev = None
            self.u_prev = self.safe_value

    def apply(self, cfg: ControllerConfig) -> None:
        """A new (validated) configuration, applied between two samples: gains of the controller
        and the observer, the nominal model's parameters, the trajectory's, the guard's limits,
        the output limit and the safe value.  The states of controller and observer continue.
        Structural choices (controller, observer and model type, parameter set) are read-only
        parameters, so they are the same by construction."""
        self.cfg = cfg
        model = cfg.nominal.model
        self.model = model
        lim = cfg.output_limit
        self.limits = Limits(-lim, lim)
        self.safe_value = cfg.output.safe_value
        if self.dz.estimator is not None:               # the compensation's settings are read-only
            self.dz.estimator.p = model.params
        self.trajectory = make_trajectory(cfg.trajectory)
        self.guard.stroke = model.angle_range
        self.guard.configure(cfg.guard)
        c = self.controller
        c.model = model
        c.set_limits(self.limits)
        c.set_params(cfg.controller_params)
        active = self.observers[0]
        active.model = model
        active.set_params(cfg.observer_params)

    HELD = "held over a loop overrun: not computed"

    def _reported_reference(self, m: Measurement) -> tuple:
        """(reference, e1) of a sample that is not controlled, for reporting only: the reference only at a
        plausible time (a stamp fault may be NaN or absurd: the trajectory is never evaluated there)."""
        ref = self.trajectory(m.t) if math.isfinite(m.t) and m.t >= 0.0 else Reference(m.t, math.nan)
        return ref, ((m.angle - ref.r) if math.isfinite(m.angle) else math.nan)

    def held_output(self, m: Measurement, u: float) -> StackOutput:
        """The record of a sample that passed while the real-time loop stalled (RtParams.overrun: skip):
        ``u``, the command held over it, with the reference at its time and no estimates.  Nothing is
        stepped: the observers and the controller see the next sample, with the true interval (``dt`` is
        the time since the last sample they saw), and ``u`` is the input they assume was held over it."""
        ref, e1 = self._reported_reference(m)
        cmd = Command(u, u, False, e1, reason=self.HELD)
        return StackOutput(cmd, ref, tuple(NO_ESTIMATE for _ in self.observers))

    def step(self, m: Measurement, age: float | None = None) -> StackOutput:
        """One sample.  ``m.t`` is the run time (0 at the first sample); ``age`` the sample's
        age on arrival, for the real-time staleness check."""
        reason = self.guard.check(m, age)
        if reason:
            ref, e1 = self._reported_reference(m)
            cmd = safe_command(self.safe_value, e1, reason)
            out = StackOutput(cmd, ref, tuple(NO_ESTIMATE for _ in self.observers))
            for o in self.adapted:
                o.feedback(cmd)
            self.u_prev = cmd.u
            self.last = out
            return out
        ref = self.trajectory(m.t)
        e1 = m.angle - ref.r
        if self.held:
            cmd = safe_command(self.safe_value, e1, f"actuator stopped: {self.held}")
            self.u_prev = cmd.u
            self.last = StackOutput(cmd, ref, tuple(NO_ESTIMATE for _ in self.observers))
            return self.last
        dt = self.dt if self.t_prev is None else (m.t - self.t_prev)
        self.t_prev = m.t
        estimates = tuple(o.step(m, self.u_prev, dt) for o in self.observers)
        est: Estimate = estimates[0]
        cmd = self.controller.step(ref, m, est, dt)
        if self.excitation.active:
            v = self.excitation.value(m.t)
            cmd = Command(cmd.u + v, cmd.u_raw + v, cmd.saturated, cmd.e1, cmd.virtual_names + ("excitation",),
                          tuple(cmd.virtual) + (v,))
        if not math.isfinite(cmd.u) or not math.isfinite(cmd.u_raw):
            # what went in, so that a non-finite output can be traced (a soak under load latched here once)
            cmd = safe_command(self.safe_value, e1, f"sample {m.k}: controller output is not finite ({cmd.u_raw})"
                               + (f": {cmd.reason}" if cmd.reason else "")
                               + f" [dt {1e3 * dt:.3g} ms; angle {m.angle:.5g} rad, p1 {m.p1:.4g}, p2 {m.p2:.4g} Pa; "
                               f"estimate x {tuple(round(float(v), 5) for v in est.states)}, d1 {est.d1:.4g}, "
                               f"d2 {est.d2:.4g}]")
            if self.cfg.guard.latch:
                self.guard.latched = cmd.reason
        else:
            u, sat = self.limits.clip(cmd.u)
            if u != cmd.u:
                cmd = Command(u, cmd.u_raw, True, cmd.e1, cmd.virtual_names, cmd.virtual)
        for o in self.adapted:
            o.feedback(cmd)
        self.u_prev = cmd.u                    # the model's input: what the drive delivers once compensated
        if self.dz.mode != "none" and not cmd.safe:
            uc, _ = self.limits.clip(self.dz.step(cmd.u, m, dt))        # ehs_core.deadzone (DZI), adaptive
            self.dz.u_applied = uc
            cmd = Command(uc, cmd.u_raw, cmd.saturated, cmd.e1, cmd.virtual_names + ("dead_band_hat",),
                          tuple(cmd.virtual) + (self.dz.b,))
        out = StackOutput(cmd, ref, estimates)
        self.last = out
        return out
