"""One loop core: the separate executables (bridge_node + controller_node) and the composed
rt_loop are the same node objects, so a live parameter change and an e-stop do the same thing in
both.  Before this, rt_loop rebuilt bare nodes whose parameters were accepted and never applied.

Both runs: ESMOBC on the bench emulator through the bridge, in real time.  The bridge's 20-ms
watchdogs are relaxed (a VM stall must not trip them first; the e-stop is what is tested)."""
import subprocess

import pytest

from conftest import call_service, executable, stop_all, wait_for
from ehs_core.files import find_config

SCENARIO = "scenarios/hw_emulated_rt_ch6a_esmobc.yaml"
RELAXED = ["-p", "ehs_bridge:safety.command_timeout:=1.0", "-p", "ehs_bridge:safety.sensor_timeout:=1.0",
           "-p", "ehs_bridge:safety.board_timeout:=2.0"]   # a VM stall is not what this test is about
LIMIT = 2.0          # rad/s: far below what ESMOBC commands on the ch6_slow trajectory


def _start(composed: bool, log_dir):
    scn = str(find_config(SCENARIO))
    if composed:
        cmds = [[executable("ehs_bringup", "rt_loop"), "--ros-args", "--params-file", scn,
                 "-p", "ehs_rt:seconds:=30.0", *RELAXED]]
    else:
        cmds = [[executable("ehs_hw_bridge", "bridge_node"), "--ros-args", "--params-file", scn, *RELAXED],
                [executable("ehs_controllers", "controller_node"), "--ros-args", "--params-file", scn]]
    return [subprocess.Popen(c, stdout=open(log_dir / f"p{i}.log", "w"), stderr=subprocess.STDOUT)
            for i, c in enumerate(cmds)]


@pytest.mark.ros
@pytest.mark.parametrize("composed", [False, True], ids=["separate-nodes", "rt_loop"])
def test_a_parameter_change_and_an_estop_act_the_same_in_both(ros, tmp_path, composed):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from std_srvs.srv import Trigger

    from ehs_msgs.msg import ActuatorCommand
    from ehs_ros import topics
    procs = _start(composed, tmp_path)
    node = ros.node(f"core_probe_{int(composed)}")
    cmds, bridge = [], []
    node.create_subscription(ActuatorCommand, topics.COMMAND, lambda m: cmds.append((m.sample, m.value)),
                             topics.TELEMETRY)
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: bridge.extend(
        {kv.key: kv.value for kv in s.values} | {"message": s.message}
        for s in m.status if s.name.endswith(": bridge")), 10)
    try:
        assert wait_for(lambda: len(cmds) > 300, timeout=40), "no commands"
        assert max(abs(u) for _, u in cmds[-200:]) > LIMIT          # the controller uses more than LIMIT

        # 1. a live parameter change takes effect at the next sample
        pc = AsyncParameterClient(node, "/ehs_controller")
        assert pc.wait_for_services(timeout_sec=10)
        fut = pc.set_parameters([Parameter("output.limit", Parameter.Type.DOUBLE, LIMIT)])
        assert wait_for(fut.done, timeout=10)
        assert fut.result().results[0].successful, fut.result().results[0].reason
        k_set = cmds[-1][0]
        assert wait_for(lambda: cmds[-1][0] > k_set + 500, timeout=20)
        after = [u for k, u in cmds if k > k_set + 50]
        assert after and max(abs(u) for u in after) <= LIMIT + 1e-9

        # 2. an e-stop latches the bridge's fault, reset clears it
        r = call_service(node, Trigger, "/ehs_bridge/estop", Trigger.Request())
        assert r.success and "latched" in r.message
        assert wait_for(lambda: any(b.get("state") == "fault" and b.get("fault") == "e-stop service"
                                    for b in bridge), timeout=10)
        r = call_service(node, Trigger, "/ehs_bridge/reset", Trigger.Request())
        assert r.message.startswith("cleared: e-stop service"), r.message
        n = len(bridge)
        assert wait_for(lambda: any(b.get("state") == "active" for b in bridge[n:]), timeout=10)
    finally:
        ros.drop(node)
        stop_all(*procs)
    logs = "".join((tmp_path / f"p{i}.log").read_text() for i in range(len(procs)))
    assert "parameters updated" in logs
