"""The declared interfaces of the three kinds of plug-in: plant models, observers, controllers.

Every algorithm of the project, and any a lab adds in its own package, is one of these.  A
class is checked when its registry loads it (:mod:`ehs_core.registry`): :func:`missing`
names every declared member it lacks, so a plug-in with a typo fails at once with a clear
message instead of deep inside a run.  The bases below implement the optional parts; a
plug-in may subclass them or implement the members itself.

Call shapes (all times are data; nothing here reads a clock):

* plant model: ``derivatives(t, x, u, d1, d2, tau)`` - the physical ODE of the true plant -
  and the reduced thesis-coordinate form (2.6)/(2.15) that observers and controllers use
  with the nominal parameters: ``f_mech, df_mech, f_press, g_in, x3_from_pressures``;
* observer: ``step(measurement, u, dt) -> Estimate`` (sampled); where ``continuous`` is
  declared, the continuous-time form ``z' = rhs(z, y1, y3, u)``, ``estimate = output(z, y1,
  y3, u)`` from ``initial(y1, y3)``;
* controller: ``step(reference, measurement, estimate, dt) -> Command`` (sampled); its
  continuous-time form is declared by ``continuous_form``: ``static`` (a pure function of
  its inputs, evaluated at every integration stage with ``dt = 0``: a sampled-data form that
  depends on the sample period reduces there to the continuous-time law), ``ode`` (own states: ``c_initial``,
  ``c_output``, ``c_rhs``) or ``none`` (discrete internal state: sampled semantics only).

This follows the split of ros2_control, whose controllers and hardware components are
plug-ins behind declared interfaces (``controller_interface::ControllerInterface``,
``hardware_interface::SystemInterface``) that pluginlib loads by name, and of
python-control, whose systems are declared right-hand-side and output functions.
"""
from __future__ import annotations

import abc
import dataclasses
import inspect
import math
from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np

from .integrators import rk4, rk4_array
from .params import ConfigError, ParamSet, pfield
from .signals import Command, Estimate, Limits, Measurement, Reference

INPUT_KINDS = ("valve_voltage", "pump_speed")
CONTINUOUS_FORMS = ("static", "ode", "none")


# ------------------------------------------------------------------------------ plant models
class PlantModel(abc.ABC):
    """A plant model for one parameter set.  The simulator integrates ``derivatives`` with the
    TRUE set; observers and controllers evaluate the reduced form with the NOMINAL set.

    State of the reduced form (thesis coordinates): x1 angle [rad], x2 velocity [rad/s],
    x3 = D P_L / J [rad/s^2]:  x2' = x3 + f_mech(x1, x2) + d1,
    x3' = f_press(x1, x2, x3) + g_in(x1, x3, u) u + d2.
    """

    Params: ClassVar[type]                 # the frozen parameter set (a ParamSet dataclass)
    kind: ClassVar[str]                    # the model's name (as registered)
    input_kind: ClassVar[str]              # valve_voltage [V] or pump_speed [rad/s]
    state_names: ClassVar[tuple]           # names of the physical integration state
    # the parameters the reduced form reads (the nominal model of observers and controllers); the
    # others act only in the physical plant.  Empty: all of them.
    nominal_params: ClassVar[tuple] = ()
    # the parameters the default input limit reads (the EHA's omega_max)
    limit_params: ClassVar[tuple] = ()

    # Members a model may provide as instance attributes (closures built per parameter set,
    # for speed) declare them here as annotations; the interface check accepts either form.
    derivatives: Callable

    def __init__(self, params):
        self.params = params

    @property
    @abc.abstractmethod
    def default_input_limit(self) -> float:
        """|u| of the actuator when the scenario gives none (10 V on the servo valve, the pump
        speed limit on the EHA)."""

    @property
    def angle_range(self) -> tuple:
        """(lo, hi) [rad]: the angles the actuator can physically reach (its stroke); unbounded when
        the model has none.  Angle limits of the guard and the bridge must lie inside it."""
        return (-math.inf, math.inf)

    @abc.abstractmethod
    def outputs(self, x) -> tuple:
        """(angle [rad], P1 [Pa], P2 [Pa]) of the physical state."""

    @abc.abstractmethod
    def initial_state(self, angle: float, p_mean: float = 2.0e6) -> tuple:
        """The physical state at rest at ``angle``."""

    @abc.abstractmethod
    def thesis_state(self, x) -> tuple:
        """(x1, x2, x3) of the physical state."""

    @abc.abstractmethod
    def load_pressure_rate(self, x, xdot) -> float:
        """d(P1 - P2)/dt from the state and its derivative."""

    # reduced form (2.6)/(2.15)
    @abc.abstractmethod
    def f_mech(self, x1: float, x2: float) -> float: ...

    @abc.abstractmethod
    def df_mech(self, x1: float, x2: float) -> float: ...

    @abc.abstractmethod
    def f_press(self, x1: float, x2: float, x3: float) -> float: ...

    @abc.abstractmethod
    def g_in(self, x1: float, x3: float, u: float) -> float: ...

    @abc.abstractmethod
    def x3_from_pressures(self, p1: float, p2: float) -> float: ...

    # the stiff part of f_mech, for implicit (IMEX) observer steps (docs/sampled.md)
    def f_mech_stiff(self, x1: float, x2: float) -> float:
        """The part of ``f_mech`` that is stiff in x2 and non-increasing (a steep smoothed Coulomb
        sign); an implicit step treats it at the new state, the rest of f_mech stays explicit.
        0 where the model declares none."""
        return 0.0

    def solve_mech_implicit(self, x1: float, b: float, h: float) -> float:
        """The x2 with ``x2 = b + h f_mech_stiff(x1, x2)``: one implicit Euler step of the stiff part
        (unique, since that part is non-increasing)."""
        return b


PLANT_MEMBERS = ("Params", "kind", "input_kind", "state_names", "default_input_limit", "derivatives",
                 "outputs", "initial_state", "thesis_state", "load_pressure_rate", "f_mech", "df_mech",
                 "f_press", "g_in", "x3_from_pressures")


# --------------------------------------------------------------------- observers, controllers
class Algorithm(abc.ABC):
    """What observers and controllers share: a frozen parameter set ``Params`` (``self.p``) that
    may change while running, a nominal ``model``, and a state that ``reset`` clears."""

    Params: ClassVar[type]
    name: ClassVar[str] = "algorithm"
    uses_pressures: ClassVar[bool] = True
    uses_model: ClassVar[bool] = True          # evaluates the nominal model (its parameters are live then)

    def __init__(self, params, model: PlantModel):
        self.model = model
        self.set_params(params)
        self.reset()

    def set_params(self, params) -> None:
        """New (validated) gains, applied from the next step on; the state is kept."""
        if not isinstance(params, self.Params):
            raise TypeError(f"{self.name}: expected {self.Params.__name__}, got {type(params).__name__}")
        self.p = params
        self.configure()

    def configure(self) -> None:
        """(Re)build what is derived from the parameters ``self.p``; called by :meth:`set_params`."""

    def reset(self) -> None:
        """Back to the state before the first sample."""


class Observer(Algorithm):
    """Base of every observer.

    Declared capabilities (class attributes):

    * ``continuous``: the observer is a continuous-time ODE (``initial``, ``rhs``, ``output``),
      so the continuous semantics integrates it together with the plant;
    * ``adapted_by_controller``: it learns on the controller's signals (Ch. 5's NN-DOB on
      sigma): the control stack hands it every command through :meth:`feedback`;
    * ``uses_pressures``: it reads the pressure term y3 (else y3 is NaN and not checked).
    """

    name: ClassVar[str] = "observer"
    continuous: ClassVar[bool] = False
    adapted_by_controller: ClassVar[bool] = False

    @abc.abstractmethod
    def step(self, m: Measurement, u: float, dt: float) -> Estimate:
        """The estimate at the sample ``m``, having held ``u`` over the ``dt`` before it."""

    def feedback(self, cmd: Command) -> None:
        """The command computed from this sample's estimate (only where ``adapted_by_controller``)."""


@dataclass(frozen=True)
class OdeParams(ParamSet):
    """Parameters every ODE observer has."""
    substeps: int = pfield(1, doc="integration sub-steps per sample", lo=1, hi=1000)
    discretization: str = pfield("rk4", doc="sampled-data form of the observer (docs/sampled.md): 'rk4' = explicit "
                                 "RK4 of the continuous form, the measurement interpolated inside the sample; "
                                 "'imex' = implicit-explicit Euler: the stiff terms (sliding-mode injections, the "
                                 "model's steep friction) at the new sample, the rest explicit (observers that "
                                 "declare it)", choices=("rk4", "imex"), runtime=False)


class OdeObserver(Observer):
    """An observer given by its continuous-time form ``initial``, ``rhs`` and ``output``.

    ``step`` is the sampled semantics: it integrates the ODE with RK4 over the sample that ends
    at the measurement, with the command ``u`` held there (zero-order hold) and the measured
    signals interpolated linearly from the previous sample to this one.  The continuous
    semantics integrates the same ``rhs`` together with the plant.  y1 is the measured angle,
    y3 = D (P1 - P2) / J the measured pressure term (NaN where pressures are not used).
    """

    continuous = True
    imex: ClassVar[bool] = False           # declares imex_step (``discretization: imex``)

    def set_params(self, params) -> None:
        if getattr(params, "discretization", "rk4") == "imex" and not self.imex:
            raise ConfigError("discretization", f"observer '{self.name}' has no implicit-explicit form "
                                                "(choose rk4)")
        super().set_params(params)

    def reset(self) -> None:
        self.z = None
        self.y_prev = None

    def signals(self, m: Measurement) -> tuple[float, float]:
        y3 = self.model.x3_from_pressures(m.p1, m.p2) if self.uses_pressures else math.nan
        return m.angle, y3

    @abc.abstractmethod
    def initial(self, y1: float, y3: float):
        """The state at the first sample (a tuple of floats, or a numpy vector)."""

    @abc.abstractmethod
    def rhs(self, z, y1: float, y3: float, u: float):
        """z' for the measured y1, y3 and the input u."""

    @abc.abstractmethod
    def output(self, z, y1: float, y3: float, u: float) -> Estimate:
        """The estimate of the state z."""

    def imex_step(self, z, y1: float, y3: float, u: float, h: float):
        """One implicit-explicit Euler step of length h ending at the measured y1, y3
        (only where ``imex`` is declared)."""
        raise NotImplementedError

    def step(self, m: Measurement, u: float, dt: float) -> Estimate:
        y1, y3 = self.signals(m)
        if self.z is None:
            z0 = self.initial(y1, y3)
            self.z = z0 if isinstance(z0, np.ndarray) else tuple(z0)
        elif self.p.discretization == "imex":
            a1, a3 = self.y_prev
            n = self.p.substeps
            h = dt / n
            z = self.z
            for i in range(1, n + 1):
                f = i / n
                z = self.imex_step(z, a1 + (y1 - a1) * f, a3 + (y3 - a3) * f, u, h)
            self.z = z
        else:
            a1, a3 = self.y_prev
            b1, b3 = (y1 - a1) / dt, (y3 - a3) / dt
            rhs = self.rhs
            integrate = rk4_array if isinstance(self.z, np.ndarray) else rk4   # vector states (Ch. 5 NN weights)
            self.z = integrate(lambda tau, z: rhs(z, a1 + b1 * tau, a3 + b3 * tau, u), 0.0, self.z, dt,
                               self.p.substeps)
        self.y_prev = (y1, y3)
        return self.output(self.z, y1, y3, u)


@dataclass(frozen=True)
class NoParams(ParamSet):
    """This algorithm has no parameters."""


class NullObserver(Observer):
    """No observer: for controllers that use only the measurement (PID, PIDVFF)."""
    Params = NoParams
    name = "none"
    uses_model = False
    uses_pressures = False

    def step(self, m: Measurement, u: float, dt: float) -> Estimate:
        return Estimate(observer="none")


OBSERVER_MEMBERS = ("Params", "name", "continuous", "adapted_by_controller", "uses_pressures", "set_params", "reset",
                    "step")
OBSERVER_CONTINUOUS_MEMBERS = ("initial", "rhs", "output")
OBSERVER_FEEDBACK_MEMBERS = ("feedback",)


# ------------------------------------------------------------------------------ controllers
class Controller(Algorithm):
    """Base of every controller.

    ``model`` is the nominal model the design uses; ``limits`` the output limits that
    anti-windup logic must know.  Declared capabilities (class attributes):

    * ``continuous_form``: ``static``, ``ode`` or ``none`` (see the module docstring);
    * ``requires_observer``: the observer names it can work with (empty: any);
    * ``uses_pressures``: it reads the measured pressures.
    """

    name: ClassVar[str] = "controller"
    continuous_form: ClassVar[str] = "none"
    requires_observer: ClassVar[tuple] = ()

    def __init__(self, params, model: PlantModel, limits: Limits):
        self.limits = limits
        super().__init__(params, model)

    def set_limits(self, limits: Limits) -> None:
        """New output limits, applied from the next step on (the anti-windup logic sees them)."""
        self.limits = limits

    @abc.abstractmethod
    def step(self, ref: Reference, m: Measurement, est: Estimate, dt: float) -> Command:
        """The command for the sample ``m``."""


CONTROLLER_MEMBERS = ("Params", "name", "continuous_form", "requires_observer", "uses_pressures", "set_params",
                      "set_limits", "reset", "step")
CONTROLLER_ODE_MEMBERS = ("c_initial", "c_output", "c_rhs")


# ------------------------------------------------------------------------- interface checks
def _has(cls, member: str) -> bool:
    if member in getattr(cls, "__abstractmethods__", ()):
        return False
    if any(member in vars(k) for k in cls.__mro__):
        return True
    return any(member in getattr(k, "__annotations__", {}) for k in cls.__mro__
               if k not in (PlantModel, Algorithm, Observer, Controller))


def _params_ok(cls) -> list:
    p = getattr(cls, "Params", None)
    if not (isinstance(p, type) and dataclasses.is_dataclass(p)):
        return ["Params (a frozen dataclass of pfield parameters, e.g. a ParamSet subclass)"]
    return []


def missing(kind: str, cls) -> list:
    """The declared members ``cls`` lacks as a plug-in of ``kind`` (plant, observer, controller);
    empty when it satisfies the interface."""
    if not inspect.isclass(cls):
        return [f"a class (got {type(cls).__name__})"]
    if kind == "plant":
        out = [m for m in PLANT_MEMBERS if not _has(cls, m)]
        if "input_kind" not in out and getattr(cls, "input_kind") not in INPUT_KINDS:
            out.append(f"input_kind one of {', '.join(INPUT_KINDS)} (got {getattr(cls, 'input_kind')!r})")
    elif kind == "observer":
        out = [m for m in OBSERVER_MEMBERS if not _has(cls, m)]
        if getattr(cls, "continuous", False):
            out += [f"{m} (declared continuous = True)" for m in OBSERVER_CONTINUOUS_MEMBERS if not _has(cls, m)]
        if getattr(cls, "imex", False) and "imex_step" not in vars(cls) and not any(
                "imex_step" in vars(k) for k in cls.__mro__ if k is not OdeObserver):
            out.append("imex_step (declared imex = True)")
        if getattr(cls, "adapted_by_controller", False):
            out += [f"{m} (declared adapted_by_controller = True)" for m in OBSERVER_FEEDBACK_MEMBERS
                    if not _has(cls, m)]
    elif kind == "controller":
        out = [m for m in CONTROLLER_MEMBERS if not _has(cls, m)]
        form = getattr(cls, "continuous_form", None)
        if form not in CONTINUOUS_FORMS:
            out.append(f"continuous_form one of {', '.join(CONTINUOUS_FORMS)} (got {form!r})")
        elif form == "ode":
            out += [f"{m} (declared continuous_form = 'ode')" for m in CONTROLLER_ODE_MEMBERS if not _has(cls, m)]
    else:
        raise ValueError(f"unknown plug-in kind {kind!r}")
    if "Params" not in out:
        out += _params_ok(cls)
    return out
