"""The composed real-time process (ehs_bringup.rt_loop) and the bench, as a user runs them."""
import time

import pytest

from conftest import LATCH_OFF


def _rt_loop(*args, timeout=60):
    import subprocess

    from conftest import executable
    return subprocess.run([executable("ehs_bringup", "rt_loop"), "--ros-args", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_rt_loop_on_the_bridge_and_emulator_runs_and_exits_cleanly():
    from ehs_core.files import find_config
    # a stall of this VM must not trip the loop's latch or the bridge's 20-ms watchdogs: a clean run and
    # exit is what is tested (the latch and the watchdogs have tests of their own)
    r = _rt_loop("--params-file", str(find_config("scenarios/hw_emulated_rt_ch6a_esmobc.yaml")),
                 "-p", "ehs_rt:seconds:=0.5", *LATCH_OFF,
                 "-p", "ehs_bridge:safety.command_timeout:=1.0", "-p", "ehs_bridge:safety.sensor_timeout:=1.0",
                 "-p", "ehs_bridge:safety.board_timeout:=2.0")
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "bench emulator on the virtual bus" in out and "loop done: ticks 501" in out


@pytest.mark.parametrize("override, message", [
    ("ehs_rt:source:=plc", "source"),                                      # not a choice
    ("ehs_rt:source:=bridge", "the bridge drives the pump"),              # a valve scenario
    ("ehs_rt.seconds:=1", "unknown parameter"),                           # the wrong (global) form
    # longer than the scenario's 20 s: the sim plant would freeze at sample 20,000 (issue 36, item 6)
    ("ehs_rt:seconds:=60.0", "longer than the scenario's run.duration (20 s)"),
])
def test_rt_loop_configuration_errors_exit_2_with_the_reason(override, message):
    from ehs_core.files import find_config
    r = _rt_loop("--params-file", str(find_config("scenarios/ch4_slow_desmo_bc.yaml")), "-p", override)
    out = r.stdout + r.stderr
    assert r.returncode == 2 and "configuration error" in out and message in out, out


STALL_TRIPS = ("command watchdog", "sensor timeout", "board heartbeat", "board: not ready")


def test_bench_runs_end_to_end_and_writes_strict_json():
    """./ehs bench with 1-s runs: every section present, strict JSON, and the telemetry reader got
    every message the loop published (readers matched -> built and sent; none lost)."""
    import json
    import subprocess
    import sys

    def no_nan(s):
        raise AssertionError(f"non-JSON constant {s}")
    r = subprocess.run([sys.executable, "-m", "ehs_tools.bench", "--seconds", "1", "--reader-seconds", "1",
                        "--bridge-seconds", "1", "--recorded-seconds", "1", "--lockstep-runs", "1", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads(r.stdout, parse_constant=no_nan)
    rec = d["recorded"]
    stock = rec["composed_ros2_bag_record"]
    # 9 (the composed loop's trip among them) + the tuned separate-process graph + 5 per recorded run
    assert len(d["checks"]) == 10 + 5 * (3 if "skipped" in stock else 4)
    assert all(isinstance(v["meets_target"], bool) for v in d["checks"].values())
    for name in ("composed", "bridge", "bridge_board_process"):   # issue 16: every sample in the recorded bag
        assert rec[name]["bag"]["complete"] and rec[name]["ticks"] == 1001, rec[name]   # every sample the loop had
        assert rec[name]["tap_exit"] == 0 and rec[name]["bare"]["ticks"] == 1000
    import shutil
    assert ("skipped" in stock) == (shutil.which("ros2") is None)
    w = d["composed_loop_with_reader"]
    sent = w["ticks"] - w["telemetry_skipped"]
    got = w["telemetry_received"]
    assert got["ehs/sensor_state"] == got["ehs/controller_state"] == got["ehs/truth"] == sent
    assert got["ehs/command"] == sent + 1                    # + the safe command on the way out
    assert d["composed_loop"]["ticks"] == 1001 and d["bare_loop"]["ticks"] == 1000
    for b in (d["bridge_loop"], d["bridge_loop_board_process"]):
        br = b["bridge"]
        assert b["ticks"] == 1001 and br["stop_frames_sent"] >= 3, b
        # the run ends with the bridge inactive; a stall of a loaded machine may trip one of its watchdogs
        # (20-ms sample and command timeouts: the bench reports it) - never any other fault (CI: a fault)
        assert br["state"] == "inactive" or (br["state"] == "fault" and br["fault"].startswith(STALL_TRIPS)), br
    for sep in (d["separate_processes_realtime"], d["separate_processes_realtime_tuned"]):
        assert sep["samples"] is not None and sep["round_trip_p99_us"] > 0, sep
    assert d["offline"]["bit_identical"] in (True, None) and d["offline_eha_ch7"]["bit_identical"] in (True, None)


def test_rt_loop_on_the_bridge_has_estop_and_reset_services(ros, tmp_path):
    """The composed loop's ehs_bridge node offers ~/estop and ~/reset as bridge_node does: estop
    latches the bridge's fault (motor stopped), reset clears it and re-enables the output."""
    import subprocess

    from std_srvs.srv import Trigger

    from conftest import executable
    from ehs_core.files import find_config
    from conftest import call_service, wait_for
    log = tmp_path / "rt.log"
    p = subprocess.Popen([executable("ehs_bringup", "rt_loop"), "--ros-args", "--params-file",
                          str(find_config("scenarios/hw_emulated_rt_ch6a_esmobc.yaml")), "-p", "ehs_rt:seconds:=6.0"],
                         stdout=open(log, "w"), stderr=subprocess.STDOUT)
    n = ros.node("rt_estop_client")
    try:
        cli = n.create_client(Trigger, "/ehs_bridge/estop")
        assert wait_for(lambda: cli.service_is_ready(), timeout=20)
        assert wait_for(lambda: "loop done" not in log.read_text() and "bench emulator" in log.read_text())
        r = call_service(n, Trigger, "/ehs_bridge/estop", Trigger.Request())
        assert r.success and "latched" in r.message
        assert wait_for(lambda: "e-stop service: motor stopped" in log.read_text()), log.read_text()[-2000:]
        r = call_service(n, Trigger, "/ehs_bridge/reset", Trigger.Request())
        assert r.message.startswith("cleared: e-stop service"), r.message
        rc = p.wait(timeout=30)
    finally:
        ros.drop(n)
        if p.poll() is None:
            p.kill()
    out = log.read_text()
    assert "e-stop service: motor stopped" in out and "reset: cleared: e-stop service" in out
    # the e-stop latch was cleared: the bridge ends inactive (close() stopped it), or - when a stall of
    # this VM kept the loop from commanding for longer than the command watchdog after the reset - in
    # a watchdog fault of its own, never in the e-stop's
    final = out[out.index("bridge stopped ("):].split("\n")[0]
    assert "e-stop" not in final and ("(inactive)" in final or "watchdog" in final or "timeout" in final), final
    # a latched end is exit 4 (issue 36): the bridge's watchdog fault, or the loop's own missed-tick latch
    # in a stall (CI: the bridge ended inactive, the loop latched: exit 4)
    stalled = "loop latched:" in out and ("consecutive missed ticks" in out or "ticks missed" in out)
    assert rc == (0 if "(inactive)" in final and not stalled else 4), (rc, final, stalled)


@pytest.mark.ros
def test_the_sim_rt_loop_has_an_estop_and_a_reset(ros, tmp_path):
    """Issue 36, item 3: the composed loop on the sim plant had no e-stop and no reset, so a latch
    (missed ticks) could only be cleared by a restart.  /ehs_rt/estop latches the loop (safe output,
    the controller holds), a second call says it is latched already, /ehs_rt/reset clears it and the
    controller resumes - in one call."""
    import subprocess

    from std_srvs.srv import Trigger

    from conftest import call_service, start_rt_loop_sim, wait_for
    from ehs_msgs.msg import ControllerState
    from ehs_ros import topics
    log = tmp_path / "rt.log"
    p = start_rt_loop_sim(log, 10.0)      # the latch off: the e-stop is tested
    n = ros.node("rt_sim_estop_client")
    seen = []
    n.create_subscription(ControllerState, topics.CONTROLLER_STATE,
                          lambda m: seen.append((m.sample, m.safe_state)), topics.TELEMETRY)
    try:
        cli = n.create_client(Trigger, "/ehs_rt/estop")
        assert wait_for(lambda: cli.service_is_ready(), timeout=30), log.read_text()[-2000:]
        assert wait_for(lambda: len(seen) > 300, timeout=30), log.read_text()[-2000:]
        assert not seen[-1][1]                                   # running, not safe
        r = call_service(n, Trigger, "/ehs_rt/estop", Trigger.Request())
        assert r.success and r.message.startswith("latched: e-stop service"), r.message
        k_stop = seen[-1][0]
        assert wait_for(lambda: any(s and k > k_stop for k, s in seen), timeout=20)
        held = len(seen)
        assert wait_for(lambda: len(seen) > held + 200, timeout=20)
        assert all(s for _k, s in seen[held:])                   # held safe until the reset
        r = call_service(n, Trigger, "/ehs_rt/estop", Trigger.Request())
        assert r.success and r.message.startswith("latched already"), r.message
        r = call_service(n, Trigger, "/ehs_rt/reset", Trigger.Request())
        assert r.success and r.message == "cleared: e-stop service", r.message
        k_reset = seen[-1][0]
        assert wait_for(lambda: any(not s and k > k_reset for k, s in seen), timeout=20)
        r = call_service(n, Trigger, "/ehs_rt/reset", Trigger.Request())
        assert r.message == "no latched fault", r.message
        assert p.wait(timeout=60) == 0, log.read_text()[-2000:]
    finally:
        ros.drop(n)
        if p.poll() is None:
            p.kill()
    out = log.read_text()
    assert "loop latched: e-stop service" in out and "reset: cleared: e-stop service" in out


@pytest.mark.ros
def test_a_parameter_storm_on_the_rt_loop_is_answered_and_leaves_the_executor_free(ros, tmp_path):
    """Issue 31: 1000 ``param set`` requests in about a second on a running rt_loop.  Every request is
    answered - applied, or refused with the reason -, the last accepted value is in effect, and the
    executor is free again at once (a request after the storm is answered in a slot or two).

    Found writing it: with a default service client (KEEP_LAST 10) 131 of the 1000 answers were lost -
    the server sent them, the client's reader history overwrote them unread.  A storm client needs the
    parameter services' QoS (depth 1000, as rclpy's own parameter client uses).  This test passes on the
    code before the relay's one-pending-task rule too: it guards the property, not that change."""
    import subprocess

    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.qos import qos_profile_parameters

    from conftest import call_service, start_rt_loop_sim, wait_for
    log = tmp_path / "rt.log"
    p = start_rt_loop_sim(log, 20.0)
    n = ros.node("rt_storm_client")
    name = "telemetry_budget_us"

    def value(x):
        return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=x))
    try:
        # one answered call first: the client's reader is matched (a request before that can be lost)
        got = call_service(n, GetParameters, "/ehs_rt/get_parameters", GetParameters.Request(names=[name]))
        assert got.values[0].double_value == 500.0
        # the client's QoS is the parameter services' own (rclpy's parameter client: depth 1000); a default
        # service client keeps the last 10 responses, and a burst of answers overwrites the rest unread
        cli = n.create_client(SetParameters, "/ehs_rt/set_parameters", qos_profile=qos_profile_parameters)
        futures = []
        for i in range(1000):           # every 10th out of range (lo 0): refused
            x = -1.0 - i if i % 10 == 3 else float(i)
            futures.append((x, cli.call_async(SetParameters.Request(parameters=[value(x)]))))
            time.sleep(0.001)           # the storm's pace: about 1000 a second
        assert wait_for(lambda: all(f.done() for _x, f in futures), timeout=60), \
            (sum(f.done() for _x, f in futures), log.read_text()[-2000:])
        for x, f in futures:
            r = f.result().results[0]
            assert r.successful == (x >= 0.0), (x, r.reason)
            if x < 0.0:
                assert name in r.reason or "0" in r.reason, r.reason
        # the executor is free: a request after the storm is answered in a slot or two, not behind a queue
        # of handed-over tasks (before: ~20 s; call_service would have given up on it)
        t0 = time.monotonic()
        got = call_service(n, GetParameters, "/ehs_rt/get_parameters", GetParameters.Request(names=[name]),
                           timeout=5.0)
        print(f"storm answered; a request after it took {1e3 * (time.monotonic() - t0):.0f} ms")
        assert got.values[0].double_value == 999.0              # the last accepted value
        assert p.wait(timeout=60) == 0, log.read_text()[-2000:]
    finally:
        ros.drop(n)
        if p.poll() is None:
            p.kill()


def test_an_exception_in_the_composed_run_still_destroys_the_nodes_and_the_ring():
    """Issue 31: compose_and_run had no try/finally - an exception left the tap process, the ring
    and the nodes alive.  Here the loop's run raises; destroy must still run (in a child process)."""
    import subprocess
    import sys

    from ehs_core.files import find_config
    code = f"""
import rclpy
from ehs_bringup import rt_loop
destroyed = []
real = rt_loop.Composed.destroy
def destroy(self):
    destroyed.append(True)
    real(self)
def boom(self):
    raise RuntimeError("the loop failed")
rt_loop.Composed.destroy, rt_loop.Composed.run = destroy, boom
rclpy.init(args=["--ros-args", "--params-file", {str(find_config("scenarios/ch4_slow_desmo_bc.yaml"))!r}])
try:
    rt_loop.compose_and_run()
except RuntimeError as e:
    print("raised:", e)
print("destroyed", destroyed)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "raised: the loop failed" in r.stdout and "destroyed [True]" in r.stdout, r.stdout + r.stderr
