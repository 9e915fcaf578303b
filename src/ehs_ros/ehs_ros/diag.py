"""/diagnostics without diagnostic_updater (there is no Python wheel of it)."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def status(name: str, hardware_id: str, level, message: str, values: dict) -> DiagnosticStatus:
    s = DiagnosticStatus()
    s.level = level
    s.name = name
    s.hardware_id = hardware_id
    s.message = message
    s.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return s


def array(stamp, *statuses) -> DiagnosticArray:
    a = DiagnosticArray()
    a.header.stamp = stamp
    a.status = list(statuses)
    return a
