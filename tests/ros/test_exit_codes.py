"""Issue 36, item 2: a run whose actuator ends latched in a safety fault does not end with exit 0.

A node that stopped safe on a latched fault (the bridge's e-stop, the sim plant's command watchdog,
the composed loop's e-stop) exits with ehs_ros.runner.EXIT_LATCHED (4) and says why in its last
ERROR line; a run that ends well still exits 0.  ``ros2 launch`` turns any of these into its own exit
code 1 (tests/bringup/test_launch_runs.py, where the launch API is installed).  Before, every one of
these processes exited 0, and so did the launch."""
from __future__ import annotations

import subprocess

import pytest

from conftest import LATCH_OFF, call_service, executable, scenario_copy, start_node, stop_all, wait_for

pytestmark = pytest.mark.ros


def test_exit_codes_say_what_they_mean():
    from ehs_ros.runner import EXIT_LATCHED, exit_meaning
    assert EXIT_LATCHED == 4 and "latched" in exit_meaning(4)
    assert exit_meaning(-9) == "killed by SIGKILL" and exit_meaning(2) == "configuration error"
    assert exit_meaning(0) == "ok"


def _trigger(ros_node, name):
    from std_srvs.srv import Trigger
    return call_service(ros_node, Trigger, name, Trigger.Request())


def test_a_bridge_stopped_in_its_e_stop_exits_4_and_one_stopped_well_exits_0(ros, tmp_path):
    """bridge_node with the in-process bench emulator, real time: Ctrl-C after an e-stop is exit 4 with
    the fault named; Ctrl-C of a bridge whose e-stop was reset is exit 0."""
    from std_srvs.srv import Trigger

    def edit(doc):
        doc["/**"]["ros__parameters"]["run"].update(mode="realtime", duration=60.0)
    f = scenario_copy(tmp_path, "hw_emulated_ch6a_esmobc.yaml", edit=edit, duration=60.0)
    n = ros.node("exit_code_client")
    try:
        for reset in (False, True):
            log = tmp_path / f"bridge_{reset}.log"
            p = start_node("ehs_hw_bridge", "bridge_node", f, log=log)
            try:
                cli = n.create_client(Trigger, "/ehs_bridge/estop")
                assert wait_for(lambda: cli.service_is_ready() and "output enabled" in log.read_text(),
                                timeout=60), log.read_text()[-2000:]
                n.destroy_client(cli)
                r = _trigger(n, "/ehs_bridge/estop")
                assert r.success, r.message
                if reset:
                    assert wait_for(lambda: "e-stop service" in _trigger(n, "/ehs_bridge/reset").message,
                                    timeout=20, step=0.5)
                stop_all(p)
            finally:
                if p.poll() is None:
                    p.kill()
            out = log.read_text()
            if reset:
                # no controller publishes: after the reset the command watchdog may latch its own fault
                # (exit 4 for that, named), never the e-stop's
                assert p.returncode in (0, 4), out[-2000:]
                assert "ended with a latched safety fault: e-stop" not in out, out[-2000:]
                if p.returncode == 4:
                    assert "ended with a latched safety fault: " in out, out[-2000:]
            else:
                assert p.returncode == 4, (p.returncode, out[-2000:])
                assert "ended with a latched safety fault: e-stop service (exit code 4)" in out, out[-2000:]
    finally:
        ros.drop(n)


def test_the_real_time_sim_plant_that_ends_in_its_command_watchdog_exits_4(ros, tmp_path):
    """plant_node in real time with the controller killed mid-run: the command watchdog latches, the
    run goes on safe to its end, and the plant exits 4 naming the watchdog."""
    import signal

    from ehs_msgs.msg import ControllerState
    from ehs_ros import topics

    def edit(doc):
        doc["/**"]["ros__parameters"]["run"].update(mode="realtime", duration=4.0, window_t0=1.0, window_t1=4.0)
    f = scenario_copy(tmp_path, "ch6a_esmobc.yaml", edit=edit, duration=4.0)
    plog, clog = tmp_path / "p.log", tmp_path / "c.log"
    seen = []
    n = ros.node("exit_code_watch")
    n.create_subscription(ControllerState, topics.CONTROLLER_STATE, lambda m: seen.append(m.sample), topics.TELEMETRY)
    ctrl = start_node("ehs_controllers", "controller_node", f, log=clog)
    plant = start_node("ehs_plant_sim", "plant_node", f, log=plog)
    try:
        # commands flow (the watchdog arms with the first), then the controller dies
        assert wait_for(lambda: len(seen) > 200, timeout=60), plog.read_text()[-2000:]
        ctrl.send_signal(signal.SIGKILL)
        ctrl.wait(timeout=10)
        assert plant.wait(timeout=60) == 4, plog.read_text()[-2000:]
    finally:
        ros.drop(n)
        stop_all(plant, ctrl)
    out = plog.read_text()
    assert "ended with a latched safety fault: command watchdog: no command for" in out, out[-2000:]


def test_a_composed_loop_that_ends_in_its_e_stop_exits_4(ros):
    """rt_loop on the sim plant, e-stopped and never reset: it runs its seconds safe, then exits 4."""
    from std_srvs.srv import Trigger

    from ehs_core.files import find_config
    p = subprocess.Popen([executable("ehs_bringup", "rt_loop"), "--ros-args", "--params-file",
                          str(find_config("scenarios/ch4_slow_desmo_bc.yaml")), "-p", "run.mode:=realtime",
                          "-p", "ehs_rt:seconds:=6.0", *LATCH_OFF],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    n = ros.node("rt_exit_code_client")
    try:
        cli = n.create_client(Trigger, "/ehs_rt/estop")
        assert wait_for(cli.service_is_ready, timeout=60)
        r = _trigger(n, "/ehs_rt/estop")
        assert r.success and r.message.startswith("latched"), r.message
        out, _ = p.communicate(timeout=60)
    finally:
        ros.drop(n)
        if p.poll() is None:
            p.kill()
    assert p.returncode == 4, out[-2000:]
    assert "ended with a latched safety fault: e-stop service (exit code 4)" in out, out[-2000:]
