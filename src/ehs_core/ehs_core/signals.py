"""The values that flow between plant, observers and controllers.

All are frozen dataclasses of plain floats: cheap to build at 1 kHz, safe to share.
Time is data (``t``), never read from a clock here.

State coordinates follow the thesis: ``x1`` angle [rad], ``x2`` angular velocity
[rad/s], ``x3`` the load-pressure term ``D P_L / J`` [rad/s^2] of (2.6)/(2.15).
``d1`` [rad/s^2] and ``d2`` [rad/s^3] are the lumped mismatched and matched
disturbances of (2.6)/(2.15).
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass

# slots where the interpreter has them (3.10+); PyPy 3.9 runs the offline batch without (docs/realtime.md)
_SLOTS = {"slots": True} if sys.version_info >= (3, 10) else {}

NAN = math.nan


@dataclass(frozen=True, **_SLOTS)
class Measurement:
    """One sensor sample as the controller sees it (SI units)."""
    k: int                 # sample counter
    t: float               # sample time [s]
    angle: float           # actuator angle [rad]
    p1: float = NAN        # forward chamber pressure [Pa]
    p2: float = NAN        # reverse chamber pressure [Pa]
    encoder_counts: int = 0
    angle_valid: bool = True
    p1_valid: bool = True
    p2_valid: bool = True


@dataclass(frozen=True, **_SLOTS)
class Reference:
    """Desired trajectory x_1d and its analytic derivatives up to third order [rad, /s^n]."""
    t: float
    r: float
    r_d: float = 0.0
    r_dd: float = 0.0
    r_ddd: float = 0.0


@dataclass(frozen=True, **_SLOTS)
class Estimate:
    """What an observer publishes: estimated states and lumped disturbances."""
    observer: str
    states: tuple = ()           # estimated thesis states (x1_hat, x2_hat, x3_hat, ...)
    state_names: tuple = ()
    d1: float = NAN              # estimate of the mismatched disturbance [rad/s^2]
    d2: float = NAN              # estimate of the matched disturbance [rad/s^3]
    rates: tuple = ()            # time derivatives of ``states``, from the observer's own equations
    d1_rate: float = NAN         # time derivative of d1 (what backstepping needs for alpha_2')
    extras: tuple = ()           # observer-specific internals (name, value) pairs

    def state(self, name: str, default: float = NAN) -> float:
        try:
            return self.states[self.state_names.index(name)]
        except ValueError:
            return default

    def rate(self, name: str, default: float = NAN) -> float:
        try:
            return self.rates[self.state_names.index(name)]
        except (ValueError, IndexError):
            return default


NO_ESTIMATE = Estimate(observer="none")


@dataclass(frozen=True, **_SLOTS)
class Command:
    """A controller output for one sample."""
    u: float                      # command after saturation [V or rad/s]
    u_raw: float                  # command before saturation
    saturated: bool
    e1: float                     # tracking error x1 - x1d [rad]
    virtual_names: tuple = ()
    virtual: tuple = ()           # virtual controls / internal terms, same order as names
    safe: bool = False            # True when this is the safe value after a fault
    reason: str = ""              # why the safe value is output


@dataclass(frozen=True, **_SLOTS)
class PlantTruth:
    """Ground truth from the simulator: true states and true lumped disturbances."""
    k: int
    t: float
    model: str
    state_names: tuple
    states: tuple                 # the physical integration state
    x1: float
    x2: float
    x3: float
    d1: float                     # true d1 of (2.6)/(2.15) w.r.t. the nominal model
    d2: float                     # true d2
    u: float                      # input actually applied over the last interval
    p1: float = NAN
    p2: float = NAN


def safe_command(value: float, e1: float, reason: str) -> Command:
    """The command a controller outputs when its input cannot be trusted."""
    return Command(u=value, u_raw=value, saturated=False, e1=e1, safe=True, reason=reason)


@dataclass(frozen=True)
class Limits:
    """Symmetric or asymmetric actuator limits."""
    lo: float
    hi: float

    def clip(self, v: float) -> tuple[float, bool]:
        if v > self.hi:
            return self.hi, True
        if v < self.lo:
            return self.lo, True
        return v, False

