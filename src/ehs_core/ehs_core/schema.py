"""The configuration schema of the loop's roles: plant, controller, shadow observer.

One schema serves YAML scenario files, ROS parameters and offline runs.  Each role's
configuration is built from a nested mapping (what a scenario gives that role) by
:func:`plant_config`, :func:`controller_config` and :func:`observer_config`::

    run:   {name, dt, duration, mode, semantics, window_t0, window_t1}    # shared by every role
    model: {type, param_set, params: {...}}                               # the NOMINAL model
    plant role:       plant: {param_set, substeps, initial_angle, input_limit, params: {...}}  (TRUE plant)
                      disturbance: {d1, d2, tau}, sensors: {...}, lockstep: {...}
    controller role:  trajectory, controller: {type, params}, observer: {type, params}, guard, output, excitation
    observer role:    observer: {type, params}, name

Loading is strict: an unknown key, a missing key, a wrong type or an out-of-range value
raises :class:`~ehs_core.params.ConfigError` naming the parameter.  Named parameter sets
(``param_set: table_3_1``) are YAML files under ``config/plants`` (:mod:`ehs_core.files`);
``params`` overrides single values on top of the set.  Algorithms and models are chosen by
their registered names (:mod:`ehs_core.registry`).  How the roles' mappings are laid out in
a file is the runtime's business (ehs_runtime.scenario), not the kernel's.
"""
from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass
from typing import Any, Mapping

from .disturbances import DisturbanceParams
from .excitation import ExcitationParams
from .files import load_param_set, param_set_names
from .params import ConfigError, ParamSet, ParamSpec, from_mapping, pfield, specs
from .registry import CONTROLLERS, OBSERVERS, PLANTS
from .safety import GuardParams
from .sensors import SensorParams
from .trajectories import PRESETS, TrajectoryParams


@dataclass(frozen=True)
class RunParams(ParamSet):
    name: str = pfield("run", doc="scenario name (appears in bags and reports)", runtime=False)
    dt: float = pfield(0.001, doc="sample period of the loop (thesis: 1 ms)", unit="s", lo=1e-6, hi=0.1,
                       runtime=False)
    duration: float = pfield(10.0, doc="length of the run (at most a day: a rig's endurance run; 86.4 M samples at "
                             "1 kHz)", unit="s", lo=0.0, lo_open=True, hi=86400.0, runtime=False)
    mode: str = pfield("lockstep", doc="lockstep (deterministic, /clock) or realtime (wall clock)",
                       choices=("lockstep", "realtime"), runtime=False)
    semantics: str = pfield("sampled", doc="offline runs: sampled (ZOH controller at dt, as the ROS graph) or "
                            "continuous (plant, observer and controller as one ODE, as the thesis's Simulink)",
                            choices=("sampled", "continuous"), runtime=False)
    window_t0: float = pfield(0.0, doc="start of the steady-state metrics window (inside the run)", unit="s", lo=0.0,
                              hi=86400.0, runtime=False)
    window_t1: float = pfield(0.0, doc="end of the metrics window; 0 = end of run (a window past the run's end "
                              "ends with the run: a shortened run keeps its scenario's window)", unit="s",
                              lo=0.0, hi=86400.0, runtime=False)

    def validate(self):
        if self.window_t1 and self.window_t1 <= self.window_t0:
            raise ConfigError("window_t1", f"must exceed window_t0 ({self.window_t0}) or be 0")
        if self.window_t0 >= self.duration:
            raise ConfigError("window_t0", f"must be inside the run (duration {self.duration} s)")

    @property
    def n_samples(self) -> int:
        return int(round(self.duration / self.dt))

    @property
    def window(self) -> tuple[float, float]:
        return self.window_t0, (self.window_t1 or self.duration)


@dataclass(frozen=True)
class PlantSection(ParamSet):
    param_set: str = pfield(doc="named TRUE parameter set of the simulated plant (config/plants)", runtime=False)
    accept_unidentified: bool = pfield(False, doc="take a param_set that ./ehs identify wrote as NOT IDENTIFIED "
                                       "(refused otherwise)", runtime=False)
    substeps: int = pfield(1, doc="RK4 sub-steps per sample (chosen by a convergence check)", lo=1, hi=10000)
    initial_angle: float = pfield(0.0, doc="initial angle (inside the actuator's stroke)", unit="rad",
                                  runtime=False)
    initial_p_mean: float = pfield(2.0e6, doc="initial mean chamber pressure (EHA)", unit="Pa", lo=0.0, hi=1.0e8,
                                   runtime=False)
    input_limit: float = pfield(0.0, doc="actuator input saturation |u| (0 = model default; at most the model "
                                "default)", unit="V or rad/s", lo=0.0)
    dead_band: float = pfield(0.0, doc="the drive's dead zone: |u| below this gives no output, above it the output is "
                              "u - sign(u) dead_band (the MD03's speed register offset; issue 19)", unit="V or rad/s",
                              lo=0.0, hi=1.0e4)
    dead_band_end: float = pfield(-1.0, doc="the dead zone at the end of the run: it drifts linearly from dead_band "
                                  "at t = 0 (temperature, load; -1 = no drift)", unit="V or rad/s", lo=-1.0, hi=1.0e4,
                                  runtime=False)


@dataclass(frozen=True)
class LockstepParams(ParamSet):
    wait_for_subscribers: int = pfield(1, doc="sensor_state subscribers (controller + shadow observers) to wait "
                                          "for before sample 0; a command publisher is always awaited", lo=0,
                                       hi=100, runtime=False)
    wait_for_telemetry: int = pfield(0, doc="ground-truth subscribers (recorders) to wait for before sample 0",
                                     lo=0, hi=100, runtime=False)
    wait_for_recorders: int = pfield(0, doc="recorders to wait for before sample 0: nodes (ros2 bag record, "
                                     "the ehs recorder) that subscribe to every per-sample topic of the graph "
                                     "(sensor_state, command, controller_state, truth, joint_states, estimates)",
                                     lo=0, hi=100, runtime=False)
    start_timeout: float = pfield(60.0, doc="give up if nobody answers before this", unit="s", lo=0.0, lo_open=True,
                                  hi=3600.0, runtime=False)
    resend_timeout: float = pfield(0.5, doc="re-publish a sample not answered within this", unit="s",
                                   lo=0.0, lo_open=True, hi=60.0)
    max_resends: int = pfield(20, doc="resends of one sample before the run aborts", lo=0, hi=100000)
    truth_every: int = pfield(1, doc="publish ground truth every N samples (0 = never)", lo=0, hi=1000000)
    joint_state_every: int = pfield(1, doc="publish sensor_msgs/JointState every N samples (0 = never)", lo=0,
                                    hi=1000000)
    clock: bool = pfield(True, doc="publish /clock (sim time) in lockstep")
    max_recorder_lag: int = pfield(500, doc="lockstep: hold the next sample while a recorder "
                                   "(ehs/_internal/recorder_progress) is more than this many samples behind, so that a "
                                   "slow recorder loses nothing and no writer queue grows (0 = never hold)", lo=0,
                                   hi=1000000)
    settle_time: float = pfield(0.5, doc="real time: wait this long after the graph connects before sample 0 "
                                         "(the first DDS samples after matching can take ~100 ms)",
                                unit="s", lo=0.0, hi=10.0, runtime=False)
    command_timeout: float = pfield(0.02, doc="real time: no command for this long holds the input at 0 and "
                                    "latches until ~/reset, as the bridge's command watchdog does", unit="s",
                                    lo=0.0, lo_open=True, hi=5.0)
    cpu_dma_latency_us: int = pfield(-1, doc="real time: hold a PM QoS request for this CPU wake-up latency while "
                                     "the plant runs (/dev/cpu_dma_latency; 0 = CPUs never enter an idle state; "
                                     "-1 = leave the system's setting)", unit="us", lo=-1, hi=2000000000,
                                     runtime=False)


@dataclass(frozen=True)
class OutputParams(ParamSet):
    limit: float = pfield(0.0, doc="controller output saturation |u| (0 = model default: 10 V or omega_max)",
                          unit="V or rad/s", lo=0.0)
    safe_value: float = pfield(0.0, doc="command output on a fault (0 V / 0 rad/s)", unit="V or rad/s")
    # the drive's dead zone, compensated on the command (issue 19; docs/identification.md)
    dead_zone: str = pfield("none", doc="dead-zone compensation: none; fixed (the smooth inverse with dead_band); "
                            "adaptive (the pump drive: the inverse with the dead band estimated from the delivered "
                            "flow, ehs_core.deadzone)", choices=("none", "fixed", "adaptive"), runtime=False)
    dead_band: float = pfield(0.0, doc="the drive's dead band to compensate (fixed), or the estimate's start "
                              "(adaptive)", unit="V or rad/s", lo=0.0, hi=1.0e4, runtime=False)
    dead_zone_smoothing: float = pfield(1.0, doc="the inverse's width around u = 0: u + b tanh(u / this), so that the "
                                        "command does not chatter between +b and -b", unit="V or rad/s", lo=0.0,
                                        lo_open=True, hi=1.0e4, runtime=False)
    adapt_time: float = pfield(1.0, doc="adaptive: the estimate's filter time constant", unit="s", lo=0.0,
                               lo_open=True, hi=1000.0, runtime=False)
    adapt_max: float = pfield(0.0, doc="adaptive: the largest estimate (projection; 0 = half the output limit)",
                              unit="V or rad/s", lo=0.0, hi=1.0e4, runtime=False)

    def validate(self):
        if self.limit and abs(self.safe_value) > self.limit:
            raise ConfigError("safe_value", f"must lie within +/-limit ({self.limit:g})")


@dataclass(frozen=True)
class ModelChoice:
    """A model type with its validated parameter set (after overrides)."""
    type: str
    param_set: str
    params: Any
    accept_unidentified: bool = False      # the section takes a set ./ehs identify wrote as NOT IDENTIFIED

    @property
    def model(self):
        """A model instance for this parameter set."""
        return PLANTS.resolve(self.type)(self.params)

    @property
    def default_limit(self) -> float:
        """The actuator's |u| when a scenario gives none (the model's default_input_limit)."""
        return self.model.default_input_limit


def _section(d: Mapping, key: str, path: str = "") -> dict:
    v = d.get(key, {})
    if v is None:
        return {}
    if not isinstance(v, Mapping):
        raise ConfigError(f"{path}{key}", f"expected a mapping, got {type(v).__name__} {v!r}")
    return dict(v)


def model_choice(d: Mapping, path: str = "model") -> ModelChoice:
    """The ``model`` section ({type, param_set, params}) of a node's parameters, validated."""
    choice, rest = _model_choice(_section(d, path), path, "type")
    _check_unknown(rest, (), f"{path}.")
    return choice


def _model_choice(sec: dict, path: str, type_key: str, model_type: str | None = None) -> ModelChoice:
    sec = dict(sec)
    mtype = model_type if model_type is not None else sec.pop(type_key, None)
    if model_type is not None:
        sec.pop(type_key, None)
    if mtype is None:
        raise ConfigError(f"{path}.{type_key}", f"missing; valid: {', '.join(PLANTS.names())}")
    if mtype not in PLANTS:
        PLANTS.check(mtype)
    set_name = sec.pop("param_set", None)
    if set_name is None:
        raise ConfigError(f"{path}.param_set", f"missing; sets for '{mtype}': {', '.join(param_set_names(mtype))}")
    accept = sec.pop("accept_unidentified", False)
    if not isinstance(accept, bool):
        raise ConfigError(f"{path}.accept_unidentified", f"true or false; got {accept!r}")
    try:
        base = load_param_set(set_name, mtype, accept_unidentified=accept)
    except ConfigError as e:
        raise ConfigError(f"{path}.param_set", e.message) from None
    over = sec.pop("params", {}) or {}
    params = from_mapping(PLANTS.resolve(mtype).Params, over, f"{path}.params", base=base)
    return ModelChoice(mtype, set_name, params, accept), sec


def _algo(sec: dict, path: str, registry, default_type: str | None = None):
    sec = dict(sec)
    name = sec.pop("type", default_type)
    if name is None:
        raise ConfigError(f"{path}.type", f"missing; valid: {', '.join(registry.names())}")
    if not isinstance(name, str):
        raise ConfigError(f"{path}.type", f"expected a string, got {name!r}")
    registry.check(name)
    cls = registry.resolve(name)
    params = from_mapping(cls.Params, sec.pop("params", {}) or {}, f"{path}.params")
    if sec:
        k = next(iter(sec))
        raise ConfigError(f"{path}.{k}", "unknown parameter; valid keys: type, params")
    return name, cls, params


def _check_unknown(d: Mapping, allowed: tuple, prefix: str = ""):
    for k in d:
        if k not in allowed:
            close = difflib.get_close_matches(str(k), allowed, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else f"; valid: {', '.join(allowed)}"
            raise ConfigError(f"{prefix}{k}", f"unknown parameter{hint}")


@dataclass(frozen=True)
class PlantConfig:
    run: RunParams
    nominal: ModelChoice
    plant: PlantSection
    true: ModelChoice
    disturbance: DisturbanceParams
    sensors: SensorParams
    lockstep: LockstepParams

    @property
    def input_limit(self) -> float:
        if self.plant.input_limit > 0:
            return self.plant.input_limit
        return self.true.default_limit


@dataclass(frozen=True)
class ControllerConfig:
    run: RunParams
    nominal: ModelChoice
    trajectory: TrajectoryParams
    controller_type: str
    controller_params: Any
    observer_type: str
    observer_params: Any
    guard: GuardParams
    output: OutputParams
    excitation: ExcitationParams = ExcitationParams()

    @property
    def output_limit(self) -> float:
        return self.output.limit if self.output.limit > 0 else self.nominal.default_limit

    @property
    def input_kind(self) -> str:
        return PLANTS.resolve(self.nominal.type).input_kind


def plant_config(d: Mapping) -> PlantConfig:
    d = dict(d)
    _check_unknown(d, ("run", "model", "plant", "disturbance", "sensors", "lockstep"))
    run = from_mapping(RunParams, _section(d, "run"), "run")
    nominal, rest = _model_choice(_section(d, "model"), "model", "type")
    _check_unknown(rest, (), "model.")
    psec = _section(d, "plant", "")
    true_over = psec.pop("params", {}) or {}
    plant = from_mapping(PlantSection, psec, "plant")
    true, _ = _model_choice({"param_set": plant.param_set, "accept_unidentified": plant.accept_unidentified,
                             "params": true_over}, "plant", "type", nominal.type)
    model = true.model
    if plant.input_limit > model.default_input_limit:
        raise ConfigError("plant.input_limit", f"must lie within the actuator's range {model.default_input_limit:g} "
                                               f"({model.input_kind}); got {plant.input_limit:g}")
    lo, hi = model.angle_range
    if not lo < plant.initial_angle < hi:
        raise ConfigError("plant.initial_angle", f"must lie inside the actuator's stroke ({lo:.4g}, {hi:.4g}) rad; "
                                                 f"got {plant.initial_angle:g}")
    return PlantConfig(
        run=run, nominal=nominal, plant=plant, true=true,
        disturbance=from_mapping(DisturbanceParams, _section(d, "disturbance"), "disturbance"),
        sensors=from_mapping(SensorParams, _section(d, "sensors"), "sensors"),
        lockstep=from_mapping(LockstepParams, _section(d, "lockstep"), "lockstep"),
    )


def controller_config(d: Mapping) -> ControllerConfig:
    d = dict(d)
    _check_unknown(d, ("run", "model", "trajectory", "controller", "observer", "guard", "output", "excitation"))
    run = from_mapping(RunParams, _section(d, "run"), "run")
    nominal, rest = _model_choice(_section(d, "model"), "model", "type")
    _check_unknown(rest, (), "model.")
    if "trajectory" not in d:
        raise ConfigError("trajectory.type", "missing: every controller needs a reference trajectory")
    traj = from_mapping(TrajectoryParams, _section(d, "trajectory"), "trajectory")
    ctype, ccls, cparams = _algo(_section(d, "controller"), "controller", CONTROLLERS)
    otype, _ocls, oparams = _algo(_section(d, "observer"), "observer", OBSERVERS, default_type="none")
    need = ccls.requires_observer
    if need and otype not in need:
        raise ConfigError("observer.type", f"controller '{ctype}' needs observer {' or '.join(need)}; got '{otype}'")
    guard = from_mapping(GuardParams, _section(d, "guard"), "guard")
    output = from_mapping(OutputParams, _section(d, "output"), "output")
    excitation = from_mapping(ExcitationParams, _section(d, "excitation"), "excitation")
    model = nominal.model
    full = model.default_input_limit
    if output.limit > full:
        raise ConfigError("output.limit", f"must lie within the actuator's range {full:g} ({model.input_kind}; "
                                          f"0 = all of it); got {output.limit:g}")
    limit = output.limit or full
    if abs(output.safe_value) > limit:
        raise ConfigError("output.safe_value", f"must lie within the output limit +/-{limit:g}; "
                                               f"got {output.safe_value:g}")
    lo, hi = model.angle_range
    if guard.angle_min >= hi or guard.angle_max <= lo:
        raise ConfigError("guard.angle_min", f"[{guard.angle_min:g}, {guard.angle_max:g}] rad lies outside the "
                                             f"actuator's stroke ({lo:.4g}, {hi:.4g}) rad")
    return ControllerConfig(
        run=run, nominal=nominal, trajectory=traj,
        controller_type=ctype, controller_params=cparams,
        observer_type=otype, observer_params=oparams, guard=guard, output=output, excitation=excitation,
    )


@dataclass(frozen=True)
class ObserverConfig:
    """A shadow observer: it estimates from the loop's sensor and command streams and
    publishes, while the controller uses its own (active) observer."""
    run: RunParams
    nominal: ModelChoice
    observer_type: str
    observer_params: Any
    label: str
    guard: GuardParams = GuardParams()     # the controller's input checks, in front of the shadow too


def observer_config(d: Mapping) -> ObserverConfig:
    d = dict(d)
    _check_unknown(d, ("run", "model", "observer", "name", "guard"))
    label = d.pop("name", None)
    if label is not None and (not isinstance(label, str) or not label.isidentifier()):
        raise ConfigError("name", f"must be a plain identifier (it becomes a topic name); got {label!r}")
    run = from_mapping(RunParams, _section(d, "run"), "run")
    nominal, rest = _model_choice(_section(d, "model"), "model", "type")
    _check_unknown(rest, (), "model.")
    otype, _ocls, oparams = _algo(_section(d, "observer"), "observer", OBSERVERS)
    guard = from_mapping(GuardParams, _section(d, "guard"), "guard")
    return ObserverConfig(run=run, nominal=nominal, observer_type=otype, observer_params=oparams,
                          label=label or otype, guard=guard)


def observer_specs(c: ObserverConfig) -> list[ParamSpec]:
    out = specs(RunParams, "run.", c.run)
    out += _model_specs("model", c.nominal, True)
    out.append(_selector("observer.type", c.observer_type, "observer algorithm", OBSERVERS.names()))
    out += specs(type(c.observer_params), "observer.params.", c.observer_params)
    out.append(ParamSpec("name", str, c.label, "label of the output topic ehs/estimate/<name>", "", None, None,
                         None, False))
    out += specs(GuardParams, "guard.", c.guard)
    return out


# ------------------------------------------------------------ parameter declarations
def _selector(name: str, value: str, doc: str, choices) -> ParamSpec:
    return ParamSpec(name, str, value, doc, "", None, None, tuple(choices), False)


def fixed(rows: list, names=None, why: str = "") -> list[ParamSpec]:
    """``rows`` with the parameters ``names`` (all when None) read-only: where they would be accepted
    and have no effect, they are refused with the reason instead."""
    out = []
    for s in rows:
        if s.runtime and (names is None or s.name.rsplit(".", 1)[-1] in names):
            s = dataclasses.replace(s, runtime=False, doc=f"{s.doc} (read-only here: {why})" if why else s.doc)
        out.append(s)
    return out


def _model_specs(prefix: str, choice: ModelChoice, with_type: bool) -> list[ParamSpec]:
    """The nominal model's parameters: those its reduced form (2.6)/(2.15) does not read are read-only."""
    out = []
    if with_type:
        out.append(_selector(f"{prefix}.type", choice.type, "model of the plant (2.6) or (2.15)", PLANTS.names()))
    out.append(ParamSpec(f"{prefix}.param_set", str, choice.param_set, "named parameter set (config/plants)",
                         "", None, None, None, False))
    out.append(ParamSpec(f"{prefix}.accept_unidentified", bool, choice.accept_unidentified,
                         "take a param_set that ./ehs identify wrote as NOT IDENTIFIED (refused otherwise)",
                         "", None, None, None, False))
    cls = PLANTS.resolve(choice.type)
    rows = specs(type(choice.params), f"{prefix}.params.", choice.params)
    unused = {f.name for f in dataclasses.fields(cls.Params)} - set(cls.nominal_params or
                                                                    [f.name for f in dataclasses.fields(cls.Params)])
    out.extend(fixed(rows, unused, "the nominal model's reduced form does not read it"))
    return out


def plant_specs(c: PlantConfig) -> list[ParamSpec]:
    """Every parameter of the plant node, with its current value as default."""
    out = specs(RunParams, "run.", c.run)
    out += fixed(_model_specs("model", c.nominal, True), set(PLANTS.resolve(c.nominal.type).limit_params),
                 "the plant's nominal model gives the ground-truth d1, d2 only; the output limit is the controller's")
    out += [s for s in specs(PlantSection, "plant.", c.plant)]
    out += specs(type(c.true.params), "plant.params.", c.true.params)
    out += specs(DisturbanceParams, "disturbance.", c.disturbance)
    sensors = specs(SensorParams, "sensors.", c.sensors)
    if not c.sensors.pressure.enabled:
        sensors = [x for x in sensors if not x.name.startswith("sensors.pressure.")] + fixed(
            [x for x in sensors if x.name.startswith("sensors.pressure.")], None, "the pressure sensor model is off")
    out += sensors
    out += specs(LockstepParams, "lockstep.", c.lockstep)
    return out


def controller_specs(c: ControllerConfig) -> list[ParamSpec]:
    out = specs(RunParams, "run.", c.run)
    model = _model_specs("model", c.nominal, True)
    if not (CONTROLLERS.resolve(c.controller_type).uses_model or OBSERVERS.resolve(c.observer_type).uses_model):
        keep = set(PLANTS.resolve(c.nominal.type).limit_params) if c.output.limit == 0 else set()
        names = {s.name.rsplit(".", 1)[-1] for s in model if s.name.startswith("model.params.")} - keep
        model = fixed(model, names, f"neither '{c.controller_type}' nor observer '{c.observer_type}' uses the "
                                    "nominal model")
    out += model
    traj = specs(TrajectoryParams, "trajectory.", c.trajectory)
    if c.trajectory.type in PRESETS:
        traj = fixed(traj, None, f"the preset '{c.trajectory.type}' fixes the shape")
    out += traj
    out.append(_selector("controller.type", c.controller_type, "controller algorithm", CONTROLLERS.names()))
    out += specs(type(c.controller_params), "controller.params.", c.controller_params)
    out.append(_selector("observer.type", c.observer_type, "observer algorithm", OBSERVERS.names()))
    out += specs(type(c.observer_params), "observer.params.", c.observer_params)
    out += specs(GuardParams, "guard.", c.guard)
    out += specs(OutputParams, "output.", c.output)
    out += specs(ExcitationParams, "excitation.", c.excitation)
    return out
