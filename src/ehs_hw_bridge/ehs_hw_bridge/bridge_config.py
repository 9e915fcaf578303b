"""The bridge's configuration (ROS-free): the ``ehs_bridge`` section of a scenario.

    ehs_bridge:
      ros__parameters:
        can: {interface: socketcan, channel: can0, bitrate: 1000000, id_command: 0x100, ...}
        md03: {gain: 0.774, dead_band: 0.5, offset: 0, acceleration: 0, direction: 1.0}
        encoder: {ppr: 5000, quadrature: 4, zero_offset: 0.0, direction: 1.0}
        transmitter: {range_min: 0.0, range_max: 2.5e7}
        safety: {command_timeout: 0.02, sensor_timeout: 0.02, angle_min: -0.2, angle_max: 1.6, pressure_max: 1.2e7}
        emulator: {enabled: false}
        autostart: true
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from ehs_core.schema import RunParams, model_choice
from ehs_core.params import ConfigError, ParamSpec, from_mapping, pfield, specs
from ehs_core.sensors import EncoderParams

from .calibration import MD03Params, TransmitterParams
from .core import BridgeParams, HomingParams, SafetyParams
from .protocol import CanParams


@dataclass(frozen=True)
class EmulatorParams:
    enabled: bool = pfield(False, doc="run the bench emulator in this process on the same CAN channel "
                           "(plant 'hw-emulated'; needs can.interface virtual)", runtime=False)
    scenario: str = pfield("", doc="scenario file whose ehs_plant section is the emulated rig", runtime=False)
    wait_for_subscribers: int = pfield(1, doc="sensor_state readers (controller, recorders) to wait for before "
                                       "sample 0", lo=0, runtime=False)
    # the emulated rig's truth, which commissioning (ehs_hw_bridge.commission) must find; the defaults
    # are the bridge's default calibration, so an emulator with none of these set matches it
    rig_md03_offset: float = pfield(0.0, doc="emulated rig: the MD03's true dead band, the speed register value "
                                    "below which its motor does not turn", lo=0.0, hi=200.0, runtime=False)
    rig_md03_gain: float = pfield(243.0 / 314.0, doc="emulated rig: the MD03's true speed register counts per rad/s",
                                  unit="1/(rad/s)", lo=0.0, lo_open=True, hi=255.0, runtime=False)
    rig_md03_direction: float = pfield(1.0, doc="emulated rig: +1 if MD03 'forward' pumps into chamber 1 (the motor's "
                                       "wiring)", choices=(1.0, -1.0), runtime=False)
    rig_encoder_direction: float = pfield(1.0, doc="emulated rig: the counter's true direction (its wiring)",
                                          choices=(1.0, -1.0), runtime=False)
    rig_encoder_zero: float = pfield(0.0, doc="emulated rig: the angle at which the board's counter reads 0 (where "
                                     "it was powered up)", unit="rad", lo=-100.0, hi=100.0, runtime=False)
    rig_index_angle: float = pfield(0.3, doc="emulated rig: the angle of the encoder's index (Z) pulse (once a "
                                    "revolution)", unit="rad", lo=-100.0, hi=100.0, runtime=False)
    rig_p1_current: float = pfield(-1.0, doc="emulated rig: transmitter 1's loop current forced to this (mA: 0 a broken "
                                   "wire, 22 a short, 3.8 pinned at NE 43's floor); negative: its true current",
                                   unit="mA", lo=-1.0, hi=30.0, runtime=False)
    rig_p2_current: float = pfield(-1.0, doc="emulated rig: transmitter 2's loop current forced (as rig_p1_current)",
                                   unit="mA", lo=-1.0, hi=30.0, runtime=False)
    faults: tuple[str, ...] = pfield((), doc="emulated rig: board-side faults injected during the run, each "
                                     "'SECONDS:FAULT' (ehs_hw_bridge.board_model.FAULTS: over-current, "
                                     "over-temperature, i2c, reset, hang, estop, p1-open, p2-open, heartbeat-lost)",
                                     runtime=False)
    board_command_timeout: float = pfield(0.05, doc="emulated board: its MotorCommand watchdog (firmware Config."
                                          "command_timeout_us; the real board's is 50 ms). Raise it only for an "
                                          "emulated bench on a machine that stalls: the board then shares this "
                                          "process (and its GIL) with the PC side", unit="s", lo=0.005, hi=5.0,
                                          runtime=False)
    board_heartbeat_timeout: float = pfield(0.2, doc="emulated board: its HeartbeatPC watchdog (firmware Config."
                                            "heartbeat_timeout_us; the real board's is 200 ms)", unit="s", lo=0.02,
                                            hi=5.0, runtime=False)
    rig_p1_offset: float = pfield(0.0, doc="emulated rig: what transmitter 1 reads above the true pressure",
                                  unit="Pa", lo=-5.0e6, hi=5.0e6, runtime=False)
    rig_p2_offset: float = pfield(0.0, doc="emulated rig: what transmitter 2 reads above the true pressure",
                                  unit="Pa", lo=-5.0e6, hi=5.0e6, runtime=False)

    def rig_md03(self, bridge_md03):
        """The emulated MD03's true mapping (the bridge's register limit)."""
        import dataclasses
        return dataclasses.replace(bridge_md03, offset=self.rig_md03_offset, gain=self.rig_md03_gain,
                                   direction=self.rig_md03_direction)

    def fault_schedule(self) -> list:
        """``faults`` as [(seconds, fault)], sorted; a malformed item is a ConfigError naming it."""
        from .board_model import FAULTS
        out = []
        for item in self.faults:
            t, sep, what = str(item).partition(":")
            try:
                ts = float(t)
            except ValueError:
                ts = math.nan
            if not sep or not math.isfinite(ts) or ts < 0 or what not in FAULTS:
                raise ConfigError("emulator.faults", f"'{item}': want 'SECONDS:FAULT', FAULT one of {', '.join(FAULTS)}")
            out.append((ts, what))
        return sorted(out)

    def board_config(self):
        """The emulated board's firmware Config: the firmware's own, with the watchdogs set here."""
        from ehs_fw import logic as fw
        cfg = fw.Config()
        cfg.command_timeout_us = int(round(self.board_command_timeout * 1e6))
        cfg.heartbeat_timeout_us = int(round(self.board_heartbeat_timeout * 1e6))
        return cfg

    def rig_currents(self) -> list:
        """[P1, P2] forced loop currents [mA], None where the transmitter reads its pressure."""
        return [c if c >= 0.0 else None for c in (self.rig_p1_current, self.rig_p2_current)]

    def rig_encoder(self, bridge_encoder):
        import dataclasses
        return dataclasses.replace(bridge_encoder, direction=self.rig_encoder_direction, zero_offset=self.rig_encoder_zero)


@dataclass(frozen=True)
class BridgeNodeConfig:
    run: RunParams
    can: CanParams
    bridge: BridgeParams
    emulator: EmulatorParams
    autostart: bool


KEYS = ("run", "model", "can", "md03", "encoder", "transmitter", "safety", "homing", "emulator", "autostart")


ENCODER_COUNTS_MAX = 2 ** 31 - 1       # EncoderCounts.Counts is a signed 32-bit signal (config/can/ehs_bench.dbc)


def _check_limits(b: BridgeParams, stroke: tuple) -> None:
    """The safety limits must be able to trip: inside what the encoder can count, inside the
    actuator's stroke (when the scenario names the model) and inside the transmitters' range."""
    s, e, tx = b.safety, b.encoder, b.transmitter
    reach = ENCODER_COUNTS_MAX / e.counts_per_rad
    lo, hi = max(e.zero_offset - reach, stroke[0]), min(e.zero_offset + reach, stroke[1])
    for name in ("angle_min", "angle_max"):
        v = getattr(s, name)
        if not lo < v < hi:
            raise ConfigError(f"safety.{name}", f"must lie inside ({lo:.4g}, {hi:.4g}) rad (the encoder's range and "
                                                f"the actuator's stroke); got {v:g}")
    if not tx.range_min < s.pressure_max <= tx.range_max:
        raise ConfigError("safety.pressure_max", f"must lie inside the transmitters' range ({tx.range_min:.4g}, "
                                                 f"{tx.range_max:.4g}] Pa, or it can never trip; got {s.pressure_max:g}")


def bridge_config(d: Mapping) -> BridgeNodeConfig:
    d = dict(d)
    for k in d:
        if k not in KEYS:
            raise ConfigError(k, f"unknown key; valid: {', '.join(KEYS)}")
    run = from_mapping(RunParams, d.get("run"), "run")
    can = from_mapping(CanParams, d.get("can"), "can")
    bridge = BridgeParams(md03=from_mapping(MD03Params, d.get("md03"), "md03"),
                          encoder=from_mapping(EncoderParams, d.get("encoder"), "encoder"),
                          transmitter=from_mapping(TransmitterParams, d.get("transmitter"), "transmitter"),
                          safety=from_mapping(SafetyParams, d.get("safety"), "safety"),
                          homing=from_mapping(HomingParams, d.get("homing"), "homing"))
    _check_limits(bridge, model_choice(d).model.angle_range if d.get("model") else (-math.inf, math.inf))
    emu = from_mapping(EmulatorParams, d.get("emulator"), "emulator")
    if emu.enabled and can.interface != "virtual":
        raise ConfigError("emulator.enabled", f"the in-process emulator needs can.interface virtual; got "
                                              f"'{can.interface}' (run bench_emulator as its own process instead)")
    if emu.enabled and not emu.scenario:
        raise ConfigError("emulator.scenario", "the scenario file of the emulated rig")
    emu.fault_schedule()                                   # refused here, with the item, if malformed
    auto = d.get("autostart", True)
    if not isinstance(auto, bool):
        raise ConfigError("autostart", f"must be true or false; got {auto!r}")
    return BridgeNodeConfig(run=run, can=can, bridge=bridge, emulator=emu, autostart=auto)


# the ehs_bridge section's groups: (prefix, what it is, parameter set); docs/parameters.md lists them
BRIDGE_GROUPS = (("can.", "the CAN interface and frame IDs", CanParams),
                 ("md03.", "the MD03 motor driver's calibration", MD03Params),
                 ("encoder.", "the encoder's calibration", EncoderParams),
                 ("transmitter.", "the 4-20 mA pressure transmitters' calibration", TransmitterParams),
                 ("safety.", "the bridge's own safety layer", SafetyParams),
                 ("homing.", "finding the encoder's zero after a board boot (the index channel)", HomingParams),
                 ("emulator.", "the in-process bench emulator", EmulatorParams))


def bridge_specs(c: BridgeNodeConfig) -> list[ParamSpec]:
    values = {"can.": c.can, "md03.": c.bridge.md03, "encoder.": c.bridge.encoder,
              "transmitter.": c.bridge.transmitter, "safety.": c.bridge.safety, "homing.": c.bridge.homing,
              "emulator.": c.emulator}
    out = specs(RunParams, "run.", c.run)
    for prefix, _doc, cls in BRIDGE_GROUPS:
        out += specs(cls, prefix, values[prefix])
    out.append(ParamSpec("autostart", bool, c.autostart, "configure and activate at start (lifecycle)", "", None,
                         None, None, False))
    return out
