"""Loop-timing statistics (ROS-free, clock-free: the caller passes the times).

Per tick: wake-up lateness against the absolute deadline (period jitter), the
sensor-to-command latency, the execution time of each stage, missed deadlines (a
tick that woke more than one period late, or whose work overran the period), and
the run of consecutive misses that the real-time loop turns into a safe state
(ros2_control's periodicity / execution-time diagnostics play the same role).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from ehs_core.params import ParamSet, pfield


@dataclass(frozen=True)
class TimingThresholds(ParamSet):
    jitter_warn_us: float = pfield(200.0, doc="p99 wake-up lateness above which /diagnostics warns", unit="us",
                                   lo=0.0, hi=1.0e6)
    jitter_error_us: float = pfield(1000.0, doc="p99 wake-up lateness above which /diagnostics is an error",
                                    unit="us", lo=0.0, hi=1.0e6)
    miss_warn_pct: float = pfield(1.0, doc="missed deadlines [% of ticks in the last second] to warn", lo=0.0,
                                  hi=100.0)
    miss_error_pct: float = pfield(5.0, doc="missed deadlines [%] for an error", lo=0.0, hi=100.0)
    exec_warn_us: float = pfield(500.0, doc="p99 sensor-to-command latency above which /diagnostics warns",
                                 unit="us", lo=0.0, hi=1.0e6)
    max_consecutive_misses: int = pfield(10, doc="after this many missed ticks in a row the output goes to its "
                                         "safe value and the fault latches (at most 10 M: ~3 h at 1 kHz)", lo=1,
                                         hi=10_000_000)
    miss_rate_trip_pct: float = pfield(30.0, doc="... and so it does when this share of the last miss_rate_ticks "
                                       "ticks missed, in runs however short (a starved loop holds its commands "
                                       "too often for a 1-kHz design; 0 = off)", lo=0.0, hi=100.0)
    miss_rate_ticks: int = pfield(200, doc="the window of miss_rate_trip_pct [ticks]", lo=10, hi=100_000)


def percentile(values, q: float) -> float:
    """The q-th percentile (0-100) by nearest rank; NaN for no values."""
    if not values:
        return math.nan
    s = sorted(values)
    i = min(len(s) - 1, max(0, math.ceil(q / 100.0 * len(s)) - 1))
    return s[i]


class StreamingQuantiles:
    """Fixed-memory percentiles of non-negative durations [s]: a log-binned histogram.

    Bins: one for [0, lo), then geometric bins of ratio (1 + rel) from lo up to hi, one overflow bin.
    A percentile by nearest rank returns the upper edge of the bin that holds that rank, clipped to
    the exact maximum seen, so it is never below the true value and at most ``rel`` above it
    (for values in [lo, hi]).  Memory is the bin array (about 2,000 counters for lo = 0.1 us,
    hi = 100 s, rel = 1 %), whatever the run's length (the log-linear bins of HdrHistogram, Tene,
    and of DDSketch, Masson, Rim and Lee, VLDB 2019, are the same idea).
    """

    def __init__(self, lo: float = 1e-7, hi: float = 100.0, rel: float = 0.01):
        self.lo, self.hi, self.rel = lo, hi, rel
        self._lg = math.log1p(rel)
        self.nbins = int(math.ceil(math.log(hi / lo) / self._lg)) + 2
        self.counts = [0] * self.nbins
        self.n = 0
        self.max = -math.inf
        self.total = 0.0

    def add(self, v: float) -> None:
        self.n += 1
        self.total += v
        if v > self.max:
            self.max = v
        if v < self.lo:
            i = 0
        elif v >= self.hi:
            i = self.nbins - 1
        else:
            i = 1 + int(math.log(v / self.lo) / self._lg)
        self.counts[i] += 1

    @property
    def maximum(self) -> float:
        return self.max if self.n else math.nan

    def __len__(self) -> int:
        return self.n

    def upper(self, i: int) -> float:
        if i == 0:
            return self.lo
        if i >= self.nbins - 1:
            return self.max
        return self.lo * math.exp(i * self._lg)

    def percentile(self, q: float) -> float:
        if not self.n:
            return math.nan
        rank = min(self.n, max(1, math.ceil(q / 100.0 * self.n)))
        c = 0
        for i, k in enumerate(self.counts):
            c += k
            if c >= rank:
                return min(self.upper(i), self.max)
        return self.max


class LoopStats:
    """Accumulates per-tick figures; ``window()`` summarises and restarts the current window.

    Memory is bounded whatever the run's length (an endurance test runs for hours): the current
    window (at most a second of ticks) is kept as lists, for exact percentiles; the run's totals are
    streaming (:class:`StreamingQuantiles`: percentiles within 1 %, exact maxima and counts), and
    ``recent`` holds the last ``keep`` ticks (lateness, busy, missed) for diagnostics.
    """

    STAGES = ("read", "estimate_control", "write", "telemetry")

    def __init__(self, period: float, thresholds: TimingThresholds = TimingThresholds(), keep: int = 2000):
        self.period = period
        self.th = thresholds
        self.ticks = 0
        self.missed = 0
        self.consecutive = 0
        self.max_consecutive = 0
        self._flags: deque = deque()         # missed (1) or not (0), the last th.miss_rate_ticks ticks
        self._flag_sum = 0
        self.max_rate_pct = 0.0               # the most of a full miss_rate_ticks window that missed [%]
        self._reset_window()
        self.all_late = StreamingQuantiles()
        self.all_latency = StreamingQuantiles()
        self.all_stage: dict = {}
        self.recent: deque = deque(maxlen=keep)

    def _reset_window(self):
        self.w_late: list = []
        self.w_latency: list = []
        self.w_stage = {s: [] for s in self.STAGES}
        self.w_ticks = 0
        self.w_missed = 0

    def tick(self, lateness: float, stages: dict, busy: float) -> bool:
        """Record one tick: ``lateness`` [s] of the wake-up, ``stages`` {name: seconds},
        ``busy`` [s] from wake-up to the end of the tick's work.  Returns True if it missed."""
        self.ticks += 1
        self.w_ticks += 1
        missed = lateness > self.period or lateness + busy > 2 * self.period
        self._flag(missed)
        if missed:
            self.missed += 1
            self.w_missed += 1
            self.consecutive += 1
            self.max_consecutive = max(self.max_consecutive, self.consecutive)
        else:
            self.consecutive = 0
        self.w_late.append(lateness)
        self.all_late.add(lateness)
        self.recent.append((lateness, busy, missed))
        if stages:          # a tick without a sample (hardware: none arrived) has no latency
            lat = stages.get("read", 0.0) + stages.get("estimate_control", 0.0) + stages.get("write", 0.0)
            self.w_latency.append(lat)
            self.all_latency.add(lat)
        for k, v in stages.items():
            self.w_stage.setdefault(k, []).append(v)
            q = self.all_stage.get(k)
            if q is None:
                q = self.all_stage[k] = StreamingQuantiles()
            q.add(v)
        return missed

    def skip(self, lateness: float | None = None) -> None:
        """A tick that never ran (a clocked loop's overrun, skipped to the current deadline): a missed tick
        in a row.  ``lateness`` [s], given for the first of a stall's ticks (the wake-up's against its
        deadline), stands for the stall in the lateness figures, as the first late tick of a loop that
        replays them would; the tick that follows the stall records its own lateness, the remainder."""
        if lateness is not None:
            self.w_late.append(lateness)
            self.all_late.add(lateness)
        self.ticks += 1
        self.w_ticks += 1
        self.missed += 1
        self.w_missed += 1
        self._flag(True)
        self.consecutive += 1
        self.max_consecutive = max(self.max_consecutive, self.consecutive)

    def _flag(self, missed: bool) -> None:
        self._flags.append(1 if missed else 0)
        self._flag_sum += 1 if missed else 0
        while len(self._flags) > self.th.miss_rate_ticks:      # a live change of the window applies at once
            self._flag_sum -= self._flags.popleft()
        if missed and len(self._flags) >= self.th.miss_rate_ticks:
            self.max_rate_pct = max(self.max_rate_pct, 100.0 * self._flag_sum / len(self._flags))

    @property
    def rate_tripped(self) -> bool:
        """miss_rate_trip_pct of the last miss_rate_ticks ticks missed (a full window: not at the start; 0: off)."""
        n, pct = self.th.miss_rate_ticks, self.th.miss_rate_trip_pct
        return pct > 0.0 and len(self._flags) >= n and self._flag_sum >= pct / 100.0 * n

    @property
    def tripped(self) -> bool:
        return self.consecutive >= self.th.max_consecutive_misses or self.rate_tripped

    def trip_reason(self) -> str:
        """Why :attr:`tripped` holds."""
        if self.consecutive >= self.th.max_consecutive_misses:
            return f"{self.consecutive} consecutive missed ticks"
        return (f"{self._flag_sum} of the last {len(self._flags)} ticks missed "
                f"({100.0 * self._flag_sum / max(len(self._flags), 1):.0f} %, limit {self.th.miss_rate_trip_pct:g} %)")

    def window(self) -> dict:
        """Summary of the ticks since the last call [us, %], with a level: ok | warn | error."""
        us = 1e6
        d = {"ticks": self.w_ticks, "missed": self.w_missed,
             "missed_pct": 100.0 * self.w_missed / self.w_ticks if self.w_ticks else 0.0,
             "jitter_p50_us": percentile(self.w_late, 50) * us, "jitter_p99_us": percentile(self.w_late, 99) * us,
             "jitter_max_us": (max(self.w_late) if self.w_late else math.nan) * us,
             "latency_p50_us": percentile(self.w_latency, 50) * us,
             "latency_p99_us": percentile(self.w_latency, 99) * us,
             "latency_max_us": (max(self.w_latency) if self.w_latency else math.nan) * us}
        for k, v in self.w_stage.items():
            d[f"{k}_p50_us"] = percentile(v, 50) * us
            d[f"{k}_p99_us"] = percentile(v, 99) * us
        th = self.th
        level = "ok"
        if d["jitter_p99_us"] > th.jitter_warn_us or d["missed_pct"] > th.miss_warn_pct or \
                d["latency_p99_us"] > th.exec_warn_us:
            level = "warn"
        if d["jitter_p99_us"] > th.jitter_error_us or d["missed_pct"] > th.miss_error_pct or self.tripped:
            level = "error"
        d["level"] = level
        self._reset_window()
        return d

    def totals(self) -> dict:
        us = 1e6
        return {"ticks": self.ticks, "missed": self.missed,
                "missed_pct": 100.0 * self.missed / self.ticks if self.ticks else 0.0,
                "max_consecutive_missed": self.max_consecutive,
                "max_miss_rate_pct": self.max_rate_pct,
                "jitter_p50_us": self.all_late.percentile(50) * us, "jitter_p99_us": self.all_late.percentile(99) * us,
                "jitter_max_us": self.all_late.maximum * us,
                "latency_p50_us": self.all_latency.percentile(50) * us,
                "latency_p99_us": self.all_latency.percentile(99) * us,
                "latency_max_us": self.all_latency.maximum * us,
                **{f"{k}_{q}_us": v.percentile(n) * us for k, v in self.all_stage.items()
                   for q, n in (("p50", 50), ("p99", 99))}}
