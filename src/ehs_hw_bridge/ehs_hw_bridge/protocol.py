"""The bench's CAN protocol (config/can/ehs_bench.dbc), encoded and decoded with cantools.

ROS-free.  Frame IDs come from YAML (:class:`CanParams`) and may differ from the DBC's
defaults: the codec maps each logical frame to its configured ID.  Every way a frame
can be bad - unknown ID, wrong DLC, bytes that do not decode - raises
:class:`FrameError` with the reason, so the caller can count it and go on.
docs/can_protocol.md describes the frames for the I/O board's firmware.
"""
from __future__ import annotations

from dataclasses import dataclass

from ehs_core.files import find_config
from ehs_core.params import ConfigError, ParamSet, pfield

FRAMES = ("MotorCommand", "EncoderCounts", "Pressures", "BoardStatus", "HeartbeatPC", "HeartbeatBoard")


@dataclass(frozen=True)
class CanParams(ParamSet):
    interface: str = pfield("virtual", doc="python-can interface: socketcan, virtual (in-process), udp_multicast, "
                            "pcan, kvaser, ...", runtime=False)
    channel: str = pfield("ehs_bench", doc="python-can channel (e.g. can0, vcan0)", runtime=False)
    bitrate: int = pfield(1000000, doc="CAN bitrate (ignored by virtual/socketcan: set with ip link)", lo=10000,
                          hi=1000000, runtime=False)
    dbc: str = pfield("can/ehs_bench.dbc", doc="DBC file of the protocol (config-relative or absolute)",
                      runtime=False)
    id_command: int = pfield(0x100, doc="MotorCommand frame ID", lo=0, hi=0x7FF, runtime=False)
    id_encoder: int = pfield(0x180, doc="EncoderCounts frame ID", lo=0, hi=0x7FF, runtime=False)
    id_pressure: int = pfield(0x181, doc="Pressures frame ID", lo=0, hi=0x7FF, runtime=False)
    id_status: int = pfield(0x182, doc="BoardStatus frame ID", lo=0, hi=0x7FF, runtime=False)
    id_heartbeat_pc: int = pfield(0x070, doc="HeartbeatPC frame ID", lo=0, hi=0x7FF, runtime=False)
    id_heartbeat_board: int = pfield(0x071, doc="HeartbeatBoard frame ID", lo=0, hi=0x7FF, runtime=False)
    log_file: str = pfield("", doc="raw CAN log (python-can writer by extension: .blf, .asc, .log); '' = off",
                           runtime=False)

    def validate(self):
        ids = [self.id_command, self.id_encoder, self.id_pressure, self.id_status, self.id_heartbeat_pc,
               self.id_heartbeat_board]
        if len(set(ids)) != len(ids):
            raise ConfigError("id_command", f"frame IDs must be distinct; got {[hex(i) for i in ids]}")

    def ids(self) -> dict:
        return dict(zip(FRAMES, (self.id_command, self.id_encoder, self.id_pressure, self.id_status,
                                 self.id_heartbeat_pc, self.id_heartbeat_board)))


def open_bus(c: CanParams):
    """The python-can bus of ``c`` (bitrate passed where the interface takes one; virtual and
    socketcan set it outside: ``ip link``).  Raises what python-can raises."""
    import can
    kw = {} if c.interface in ("virtual", "socketcan") else {"bitrate": c.bitrate}
    return can.Bus(interface=c.interface, channel=c.channel, receive_own_messages=False, **kw)


class FrameError(ValueError):
    """A received frame that cannot be used; ``kind`` is unknown_id, wrong_dlc or undecodable."""

    def __init__(self, kind: str, message: str):
        self.kind = kind
        super().__init__(message)


class Codec:
    def __init__(self, p: CanParams):
        import cantools
        path = find_config(p.dbc)
        try:
            self.db = cantools.database.load_file(str(path))
        except Exception as e:  # noqa: BLE001 - cantools raises several parse errors
            raise ConfigError("can.dbc", f"{path}: cannot load the DBC: {e}") from None
        self.msgs = {}
        for name in FRAMES:
            try:
                self.msgs[name] = self.db.get_message_by_name(name)
            except KeyError:
                raise ConfigError("can.dbc", f"{path}: no frame '{name}'") from None
        self.id_of = p.ids()
        self.name_of = {i: n for n, i in self.id_of.items()}

    def encode(self, name: str, values: dict) -> tuple[int, bytes]:
        m = self.msgs[name]
        return self.id_of[name], bytes(m.encode(values, scaling=True, padding=True, strict=True))

    def decode(self, arb_id: int, data: bytes) -> tuple[str, dict]:
        name = self.name_of.get(arb_id)
        if name is None:
            raise FrameError("unknown_id", f"unknown frame ID {arb_id:#x}")
        m = self.msgs[name]
        if len(data) != m.length:
            raise FrameError("wrong_dlc", f"{name} ({arb_id:#x}) with DLC {len(data)}, expected {m.length}")
        try:
            return name, m.decode(bytes(data), decode_choices=False, scaling=True)
        except Exception as e:  # noqa: BLE001
            raise FrameError("undecodable", f"{name} ({arb_id:#x}): {e}") from None
