"""Messages <-> ehs_core dataclasses.  Floats pass through unchanged (float64 both ways),
which is what makes a lockstep run over topics bit-identical to the offline loop."""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from ehs_msgs.msg import ActuatorCommand, ControllerState, PlantTruth, SensorState, StateEstimate
from sensor_msgs.msg import JointState

from ehs_core.signals import Command, Estimate, Measurement, PlantTruth as Truth, Reference

MODES = {"valve_voltage": ActuatorCommand.MODE_VALVE_VOLTAGE, "pump_speed": ActuatorCommand.MODE_PUMP_SPEED}


def stamp(t: float) -> Time:
    """Sample time [s] -> builtin_interfaces/Time (exact for multiples of 1 ns)."""
    s = Time()
    set_stamp(s, t)
    return s


def set_stamp(dst: Time, t: float) -> None:
    """Write sample time [s] into an existing Time (the loops reuse their messages)."""
    ns = int(round(t * 1e9))
    dst.sec = ns // 1_000_000_000
    dst.nanosec = ns % 1_000_000_000


def stamp_to_s(s: Time) -> float:
    return s.sec + s.nanosec * 1e-9


# the fields SensorState and Measurement share by name (besides sample/k and the stamp/t)
SENSOR_FIELDS = ("angle", "p1", "p2", "encoder_counts", "angle_valid", "p1_valid", "p2_valid")


def sensor_msg(m: Measurement, frame: str = "actuator", msg: SensorState | None = None) -> SensorState:
    """``msg`` given: filled in place, every field written (a loop's preallocated message: ~1 us
    instead of ~7 us for a new one)."""
    if msg is None:
        msg = SensorState()
    msg.header.frame_id = frame
    set_stamp(msg.header.stamp, m.t)
    msg.sample = m.k
    for f in SENSOR_FIELDS:
        setattr(msg, f, getattr(m, f))
    return msg


def measurement(msg: SensorState, t: float | None = None) -> Measurement:
    """``t`` overrides the stamp (the lockstep plant sends t = k dt exactly in ``t``)."""
    return Measurement(k=msg.sample, t=stamp_to_s(msg.header.stamp) if t is None else t,
                       **{f: getattr(msg, f) for f in SENSOR_FIELDS})


def command_msg(c: Command, k: int, t: float, mode: str, msg: ActuatorCommand | None = None) -> ActuatorCommand:
    """``msg`` given: filled in place (every field is written)."""
    if msg is None:
        msg = ActuatorCommand()
    set_stamp(msg.header.stamp, t)
    msg.sample = k
    msg.mode = MODES[mode]
    msg.value = c.u if math.isfinite(c.u) else 0.0     # NaN is never published as a command
    msg.saturated = c.saturated
    msg.safe_state = c.safe
    msg.reason = c.reason
    return msg


def controller_state_msg(name: str, k: int, ref: Reference, c: Command,
                         msg: ControllerState | None = None) -> ControllerState:
    """``msg`` given: filled in place (every field is written)."""
    if msg is None:
        msg = ControllerState()
    set_stamp(msg.header.stamp, ref.t)
    msg.sample = k
    msg.controller = name
    msg.reference, msg.reference_d1, msg.reference_d2, msg.reference_d3 = ref.r, ref.r_d, ref.r_dd, ref.r_ddd
    msg.tracking_error = c.e1
    msg.virtual_names = list(c.virtual_names)
    msg.virtual_controls = [float(v) for v in c.virtual]
    msg.command_raw = c.u_raw
    msg.command = c.u
    msg.saturated = c.saturated
    msg.safe_state = c.safe
    msg.reason = c.reason
    return msg


def estimate_msg(e: Estimate, k: int, t: float) -> StateEstimate:
    msg = StateEstimate()
    msg.header.stamp = stamp(t)
    msg.sample = k
    msg.observer = e.observer
    msg.state_names = list(e.state_names)
    msg.states = [float(v) for v in e.states]
    msg.d1 = e.d1
    msg.d2 = e.d2
    return msg


def truth_msg(tr: Truth, msg: PlantTruth | None = None) -> PlantTruth:
    """``msg`` given: filled in place (every field is written)."""
    if msg is None:
        msg = PlantTruth()
    set_stamp(msg.header.stamp, tr.t)
    msg.sample = tr.k
    msg.model = tr.model
    msg.state_names = list(tr.state_names)
    msg.states = [float(v) for v in tr.states]
    msg.x1, msg.x2, msg.x3, msg.d1, msg.d2 = tr.x1, tr.x2, tr.x3, tr.d1, tr.d2
    msg.u, msg.p1, msg.p2 = tr.u, tr.p1, tr.p2
    return msg


def joint_state_msg(m: Measurement, velocity: float = math.nan, joint: str = "actuator") -> JointState:
    """For PlotJuggler / Foxglove / rqt_plot: position, velocity (if known), effort = load pressure [Pa]."""
    msg = JointState()
    msg.header.stamp = stamp(m.t)
    msg.name = [joint]
    msg.position = [m.angle]
    msg.velocity = [] if math.isnan(velocity) else [velocity]
    msg.effort = [m.p1 - m.p2]
    return msg
