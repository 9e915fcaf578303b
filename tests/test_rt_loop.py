"""Issue 7: loop-timing statistics and the composed real-time loop (behaviour, not speed:
the figures are ./ehs bench's job)."""
import math
import time

import pytest

from ehs_core.timing import LoopStats, TimingThresholds, percentile


def test_percentiles_by_nearest_rank():
    v = list(range(1, 101))
    assert percentile(v, 50) == 50 and percentile(v, 99) == 99 and percentile(v, 100) == 100
    assert math.isnan(percentile([], 50))


def test_misses_levels_and_the_consecutive_miss_trip():
    st = LoopStats(1e-3, TimingThresholds(max_consecutive_misses=3, miss_warn_pct=1.0, miss_error_pct=5.0))
    for _ in range(97):
        assert not st.tick(50e-6, {"read": 10e-6, "estimate_control": 30e-6, "write": 20e-6}, 100e-6)
    assert st.tick(1.5e-3, {}, 0.0)                 # woke more than a period late
    assert st.tick(10e-6, {}, 2.5e-3)               # its work overran two periods
    assert not st.tripped and st.consecutive == 2
    assert st.tick(1.2e-3, {}, 0.0) and st.tripped
    w = st.window()
    assert w["ticks"] == 100 and w["missed"] == 3 and w["missed_pct"] == pytest.approx(3.0)
    assert w["level"] == "error"                    # tripped
    assert w["latency_p50_us"] == pytest.approx(60.0)
    assert st.window()["ticks"] == 0                # the window restarts


def test_composed_loop_runs_at_the_period_and_trips_on_consecutive_misses(tmp_path):
    from conftest import short_scenario
    from ehs_bringup.rt_loop import RtLoop, RtParams
    from ehs_core.config import load_scenario
    scn = load_scenario(short_scenario(tmp_path, duration=0.3, name="ch4_slow_desmo_bc.yaml"))
    loop = RtLoop(scn.plant, scn.controller, RtParams())
    res = loop.run()
    assert res["ticks"] == 301 and res["seconds"] == pytest.approx(0.3, abs=0.1)
    assert not res["latched"] or "consecutive" in res["latched"]
    # a controller that takes 3 ms per step: misses in a row -> the output is held at its safe value
    slow = RtLoop(scn.plant, scn.controller, RtParams(thresholds=TimingThresholds(max_consecutive_misses=5)))
    step = slow.stack.step
    sent = []

    def slow_step(m, age=None):
        time.sleep(3e-3)
        return step(m, age)
    slow.stack.step = slow_step
    real_advance = slow.plant.advance
    slow.plant.advance = lambda u: (sent.append(u), real_advance(u))
    slow.n = 40
    res = slow.run()
    assert "consecutive missed ticks" in res["latched"] and res["max_consecutive_missed"] >= 5
    assert sent[-1] == 0.0 and all(u == 0.0 for u in sent[6:])
