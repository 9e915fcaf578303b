"""The node graph, with real rclpy nodes in real processes (no mocks of ROS)."""
from __future__ import annotations

import math
import signal
import time

import pytest

from conftest import call_service, run_to_exit, short_scenario, start_node, wait_for

pytestmark = pytest.mark.ros


# ---------------------------------------------------------------- configuration errors
def test_plant_node_with_bad_yaml_exits_naming_the_parameter(tmp_path):
    def edit(doc):
        doc["ehs_plant"]["ros__parameters"]["plant"]["params"] = {"J": -0.2}
    f = short_scenario(tmp_path, edit=edit)
    code, out = run_to_exit(start_node("ehs_plant_sim", "plant_node", f))
    assert code == 2, out
    assert "plant.params.J" in out and "-0.2" in out
    assert "Traceback" not in out


def test_controller_node_with_unknown_controller_lists_valid_ones(tmp_path):
    def edit(doc):
        doc["ehs_controller"]["ros__parameters"]["controller"]["type"] = "pidd"
    f = short_scenario(tmp_path, edit=edit)
    code, out = run_to_exit(start_node("ehs_controllers", "controller_node", f))
    assert code == 2, out
    assert "controller.type" in out and "pidd" in out and "pidvff" in out
    assert "Traceback" not in out


def test_node_with_unknown_key_suggests_the_right_one(tmp_path):
    f = short_scenario(tmp_path)
    code, out = run_to_exit(start_node("ehs_controllers", "controller_node", f,
                                       "-p", "controller.params.kpp:=3.0"))
    assert code == 2, out
    assert "controller.params.kpp" in out and "kp" in out


def test_node_with_unparsable_yaml(tmp_path):
    f = tmp_path / "broken.yaml"
    f.write_text("/**:\n  ros__parameters:\n    run: {dt: [\n")
    code, out = run_to_exit(start_node("ehs_plant_sim", "plant_node", f))
    assert code == 2 and "params file" in out and "Traceback" not in out


# ---------------------------------------------------------------- lockstep determinism
class Collector:
    """Keeps the ground truth the plant published, per sample.  PlantTruth of sample k+1 carries
    the input held over [t_k, t_k+1]: the controller's command answering sample k."""

    def __init__(self, ros, name):
        from ehs_msgs.msg import PlantTruth
        from ehs_ros import topics
        self.ros = ros
        self.node = ros.node(name)
        self.truth = {}
        self.node.create_subscription(PlantTruth, topics.TRUTH,
                                      lambda m: self.truth.__setitem__(m.sample, m), topics.TELEMETRY)

    def close(self):
        self.ros.drop(self.node)


def lockstep_run(ros, scenario, tag, tmp_path, n=1000):
    col = Collector(ros, f"collector_{tag}")
    try:
        plant = start_node("ehs_plant_sim", "plant_node", scenario, "-p", "lockstep.wait_for_telemetry:=1",
                           log=tmp_path / f"plant_{tag}.log")
        ctrl = start_node("ehs_controllers", "controller_node", scenario, log=tmp_path / f"ctrl_{tag}.log")
        assert plant.wait(timeout=120) == 0, (tmp_path / f"plant_{tag}.log").read_text()
        assert ctrl.wait(timeout=30) == 0, (tmp_path / f"ctrl_{tag}.log").read_text()
        assert wait_for(lambda: len(col.truth) >= n + 1, timeout=10), f"{len(col.truth)} truth samples"
        cmds = [col.truth[k + 1].u for k in range(n)]
        x1 = [col.truth[k].x1 for k in range(n + 1)]
        return cmds, x1
    finally:
        col.close()


def test_lockstep_over_topics_is_deterministic_and_equals_offline(ros, tmp_path):
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.runners import run_offline
    scn = short_scenario(tmp_path, duration=1.0)
    c1, x1 = lockstep_run(ros, scn, "a", tmp_path)
    c2, x2 = lockstep_run(ros, scn, "b", tmp_path)
    assert len(c1) == 1000 and len(x1) == 1001
    assert c1 == c2 and x1 == x2                          # two runs over topics: identical
    off = run_offline(load_scenario(scn))
    assert c1 == off.u[:1000]                              # and identical to the offline loop
    truth_x1 = [v + r for v, r in zip(off.e, off.r)]
    assert max(abs(a - b) for a, b in zip(x1, truth_x1)) < 1e-15
    assert max(abs(v) for v in c1) > 0.5                   # the loop really did something


def test_lockstep_with_noisy_sensors_equals_offline(ros, tmp_path):
    """The pressure noise is drawn once per published sample, as offline: nothing else in the
    plant node may draw from the sensor model's generator (start-up included)."""
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.runners import run_offline

    def noisy(doc):
        doc["ehs_plant"]["ros__parameters"]["sensors"] = {
            "pressure": {"enabled": True, "noise_std": 2.0e4, "bits": 0}, "seed": 7}
    scn = short_scenario(tmp_path, duration=0.3, name="ch4_slow_deso_bc.yaml", edit=noisy, tag="noisy")
    c, _ = lockstep_run(ros, scn, "noisy", tmp_path, n=300)
    off = run_offline(load_scenario(scn))
    quiet = run_offline(load_scenario(short_scenario(tmp_path, duration=0.3, name="ch4_slow_deso_bc.yaml")))
    assert off.u != quiet.u                               # the noise reaches the commands (DESO uses pressures)
    assert c == off.u[:300]


def test_lockstep_comparison_would_see_a_changed_gain(ros, tmp_path):
    """Sanity of the determinism test: a different gain gives different commands."""
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.runners import run_offline
    scn = short_scenario(tmp_path, duration=1.0)

    def edit(doc):
        doc["ehs_controller"]["ros__parameters"]["controller"]["params"]["kp"] = 751.0
    other = short_scenario(tmp_path, duration=1.0, edit=edit, tag="_kp751")
    assert run_offline(load_scenario(scn)).u != run_offline(load_scenario(other)).u


# ---------------------------------------------------------------- bad sensor data
class FakeSensor:
    """Publishes hand-made SensorState samples to a real controller node."""

    def __init__(self, ros, name="fake_sensor"):
        from ehs_msgs.msg import ActuatorCommand, ControllerState, SensorState
        from ehs_ros import topics
        self.node = ros.node(name)
        self.pub = self.node.create_publisher(SensorState, topics.SENSOR_STATE, topics.LOOP)
        self.cmd, self.state = {}, {}
        self.sub = self.node.create_subscription(ActuatorCommand, topics.COMMAND,
                                                 lambda m: self.cmd.__setitem__(m.sample, m), topics.LOOP)
        self.node.create_subscription(ControllerState, topics.CONTROLLER_STATE,
                                      lambda m: self.state.__setitem__(m.sample, m), topics.TELEMETRY)
        self.SensorState = SensorState

    def connected(self):
        return self.pub.get_subscription_count() >= 1 and self.sub.get_publisher_count() >= 1

    def send(self, k, angle=0.0, p1=5e6, p2=5e6, t=None, valid=True):
        from ehs_ros.convert import stamp
        m = self.SensorState()
        m.header.stamp = stamp(k * 0.001 if t is None else t)
        m.sample = k
        m.angle, m.p1, m.p2 = angle, p1, p2
        m.angle_valid = m.p1_valid = m.p2_valid = valid
        # a sample published while the controller's reader has not yet matched our writer is lost
        # (DDS matching is asymmetric); re-send it, as the lockstep plant does
        for _ in range(10):
            self.pub.publish(m)
            if wait_for(lambda: k in self.cmd, timeout=0.5):
                return self.cmd[k]
        raise AssertionError(f"no command for sample {k}")


@pytest.fixture
def controller(ros, tmp_path):
    def edit(doc):
        doc["ehs_controller"]["ros__parameters"]["guard"] = {"use_pressures": True, "angle_max": 1.0}
    f = short_scenario(tmp_path, duration=100.0, edit=edit)
    procs = []

    def start(*extra):
        p = start_node("ehs_controllers", "controller_node", f, *extra, log=tmp_path / f"ctrl{len(procs)}.log")
        procs.append(p)
        return p
    yield start
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            p.wait(timeout=10)


@pytest.mark.parametrize("bad, why", [
    (dict(angle=math.nan), "angle is nan"),
    (dict(angle=2.0), "outside"),
    (dict(p1=math.inf), "p1 is inf"),
    (dict(valid=False), "flagged invalid"),
])
def test_bad_sample_gives_the_safe_value_and_says_why(ros, controller, bad, why):
    controller()
    s = FakeSensor(ros)
    try:
        assert wait_for(s.connected)
        good = s.send(0, angle=0.0)
        assert not good.safe_state
        c = s.send(1, **bad)
        assert c.safe_state and c.value == 0.0 and why in c.reason
        assert wait_for(lambda: 1 in s.state)
        assert s.state[1].safe_state and why in s.state[1].reason
        c = s.send(2)                       # the fault latches: still safe
        assert c.safe_state and c.value == 0.0 and "latched" in c.reason
        assert all(math.isfinite(m.value) for m in s.cmd.values())
    finally:
        ros.drop(s.node)


def test_stale_sample_counter(ros, controller):
    controller()
    s = FakeSensor(ros, "fake_sensor_stale")
    try:
        assert wait_for(s.connected)
        assert not s.send(5).safe_state
        s.cmd.clear()
        c = s.send(3)
        assert c.safe_state and c.value == 0.0 and "stale" in c.reason
    finally:
        ros.drop(s.node)


def test_old_stamp_in_real_time(ros, controller):
    controller("-p", "run.mode:=realtime", "-p", "guard.max_age:=0.5", "-p", "guard.latch:=false")
    s = FakeSensor(ros, "fake_sensor_rt")
    try:
        assert wait_for(s.connected)
        # stamped in the past (no sleep for the age: the stamps say it); the run starts at sample 0's
        now = time.time()
        c = s.send(0, t=now - 1.6)
        assert c.safe_state and "ms old" in c.reason, c.reason
        c = s.send(1, t=now - 1.5)            # newer than sample 0, but 1.5 s old on arrival
        assert c.safe_state and c.value == 0.0 and "ms old" in c.reason
        assert not s.send(2, t=time.time()).safe_state      # unlatched: fresh data is used again
    finally:
        ros.drop(s.node)


def test_reset_service_clears_a_latched_fault(ros, controller):
    from std_srvs.srv import Trigger
    controller()
    s = FakeSensor(ros, "fake_sensor_reset")
    try:
        assert wait_for(s.connected)
        s.send(0)
        assert s.send(1, angle=math.nan).safe_state
        r = call_service(s.node, Trigger, "/ehs_controller/reset", Trigger.Request())
        assert r.success and "angle is nan" in r.message
        assert not s.send(2).safe_state
    finally:
        ros.drop(s.node)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_controller_sends_safe_value_when_stopped(ros, controller, sig):
    p = controller()
    s = FakeSensor(ros, f"fake_sensor_sig{int(sig)}")
    try:
        assert wait_for(s.connected)
        c = s.send(0, angle=-0.3)                # far from the reference: a large command
        assert abs(c.value) > 1.0
        p.send_signal(sig)
        assert wait_for(lambda: 1 in s.cmd, timeout=10)
        last = s.cmd[1]
        assert last.value == 0.0 and last.safe_state and "stopped" in last.reason
        assert p.wait(timeout=10) == 0       # a requested stop that reached the safe state (issue 17)
    finally:
        ros.drop(s.node)


def test_gain_change_is_validated_and_applied_between_ticks(ros, controller):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    controller()
    s = FakeSensor(ros, "fake_sensor_params")
    try:
        assert wait_for(s.connected)
        def set_kp(v):
            req = SetParameters.Request()
            req.parameters = [Parameter(name="controller.params.kp",
                                        value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v))]
            return call_service(s.node, SetParameters, "/ehs_controller/set_parameters", req).results[0]

        u0 = s.send(0, angle=-0.001).value
        r = set_kp(-5.0)
        assert not r.successful and "controller.params.kp" in r.reason
        assert s.send(1, angle=-0.001).value == pytest.approx(u0, rel=1e-2)   # old gain kept
        assert set_kp(1500.0).successful
        u2 = s.send(2, angle=-0.001).value
        assert u2 > 1.5 * u0                                                   # new gain in use
    finally:
        ros.drop(s.node)


def test_parameters_are_declared_with_descriptors_and_ranges(ros, controller):
    from rcl_interfaces.srv import DescribeParameters, GetParameters
    controller()
    n = ros.node("param_reader")
    try:
        kp, mtype, J = call_service(n, DescribeParameters, "/ehs_controller/describe_parameters",
                                    DescribeParameters.Request(names=["controller.params.kp", "model.type",
                                                                      "model.params.J"])).descriptors
        assert "proportional gain" in kp.description and not kp.read_only
        assert kp.floating_point_range[0].from_value == 0.0
        assert mtype.read_only and "valve" in mtype.description
        assert "kg m^2" in J.description
        vals = call_service(n, GetParameters, "/ehs_controller/get_parameters",
                            GetParameters.Request(names=["controller.params.kp", "model.params.B"])).values
        assert [v.double_value for v in vals] == [750.0, 80.0]   # the YAML's gain and Table 5-2's B
    finally:
        ros.drop(n)


def test_realtime_mode_runs_at_the_wall_clock(tmp_path):
    def edit(doc):
        doc["/**"]["ros__parameters"]["run"]["mode"] = "realtime"
        doc["ehs_controller"]["ros__parameters"]["guard"]["max_age"] = 0.5
        # this VM stalls a process for up to ~100 ms: watchdogs that a stall must not trip (a 55-ms
        # stall latched the plant's 20-ms command watchdog in CI); tests/safety prove the watchdogs
        doc["ehs_controller"]["ros__parameters"]["guard"]["sensor_timeout"] = 0.5
        doc["ehs_plant"]["ros__parameters"]["lockstep"] = {"command_timeout": 0.5}
    f = short_scenario(tmp_path, duration=1.0, edit=edit)
    plant = start_node("ehs_plant_sim", "plant_node", f, log=tmp_path / "p.log")
    ctrl = start_node("ehs_controllers", "controller_node", f, log=tmp_path / "c.log")
    assert plant.wait(timeout=30) == 0
    assert ctrl.wait(timeout=10) == 0
    plog, clog = (tmp_path / "p.log").read_text(), (tmp_path / "c.log").read_text()
    assert "run ended at sample 1000 (code 0)" in plog, plog
    # paced by the wall clock: the plant's own count of its rate is at most 1 kHz (a stall only lowers
    # it; an unpaced plant runs thousands of steps a second - the old check, the test's own clock around
    # both processes' start-up, held for any plant)
    import re
    rate = float(re.search(r"(\d+) steps/s", plog).group(1))
    assert rate <= 1050.0, plog
    assert "safe state" not in clog, clog                     # stamps and ages are consistent
    # the two-process latency is measured: sample k published -> command k back at the plant
    import re
    m = re.search(r"round trip sample->command p50 (\d+) / p99 (\d+) us over (\d+) answers", plog)
    assert m, plog
    p50, p99, answers = map(int, m.groups())
    assert 0 < p50 <= p99 and answers >= 500                  # most samples answered before the next one


def test_shadow_observers_estimate_on_the_same_data_as_offline(ros, tmp_path):
    """Plant + controller (DESMO-BC) + two shadow observer nodes; their estimates equal the
    same observers stepped offline on the same samples and commands."""
    from ehs_runtime.scenario import load_scenario
    from ehs_core.registry import OBSERVERS
    from ehs_runtime.plant import PlantSimulator
    from ehs_runtime.stack import ControlStack
    from ehs_msgs.msg import StateEstimate
    from ehs_ros import topics
    f = short_scenario(tmp_path, duration=0.5, name="ch4_slow_desmo_bc.yaml")
    got = {"deso": {}, "eso_fast": {}}
    n = ros.node("estimate_collector")
    for label in got:
        n.create_subscription(StateEstimate, f"{topics.ESTIMATE}/{label}",
                              lambda m, lb=label: got[lb].__setitem__(m.sample, m), topics.TELEMETRY)
    try:
        obs = [start_node("ehs_observers", "observer_node", f, "-r", "__node:=obs_deso",
                          "-p", "observer.type:=deso", log=tmp_path / "o1.log"),
               start_node("ehs_observers", "observer_node", f, "-r", "__node:=obs_eso", "-p", "observer.type:=eso",
                          "-p", "observer.params.omega:=600.0", "-p", "name:=eso_fast", log=tmp_path / "o2.log")]
        assert wait_for(lambda: n.count_publishers(f"{topics.ESTIMATE}/deso") and
                        n.count_publishers(f"{topics.ESTIMATE}/eso_fast"), timeout=15)
        plant = start_node("ehs_plant_sim", "plant_node", f, "-p", "lockstep.wait_for_subscribers:=3",
                           log=tmp_path / "p.log")
        ctrl = start_node("ehs_controllers", "controller_node", f, log=tmp_path / "c.log")
        assert plant.wait(timeout=60) == 0, (tmp_path / "p.log").read_text()
        assert ctrl.wait(timeout=20) == 0
        for o, log in zip(obs, ("o1.log", "o2.log")):
            assert o.wait(timeout=20) == 0, (tmp_path / log).read_text()
        if not wait_for(lambda: all(len(v) == 501 for v in got.values()), timeout=10):
            missing = {k: sorted(set(range(501)) - set(v)) for k, v in got.items()}
            raise AssertionError(f"estimates missing at the collector: "
                                 f"{ {k: (len(m), m[:3], m[-3:]) for k, m in missing.items()} }\n"
                                 + "\n".join((tmp_path / log).read_text() for log in ("o1.log", "o2.log")))
        # offline: the same samples and commands through the same classes
        scn = load_scenario(f)
        plant_o, stack = PlantSimulator(scn.plant), ControlStack(scn.controller)
        model = scn.controller.nominal.model
        from ehs_observers.eso import DESOParams, ESOParams
        shadows = {"deso": OBSERVERS.resolve("deso")(DESOParams(), model),
                   "eso_fast": OBSERVERS.resolve("eso")(ESOParams(omega=600.0), model)}
        u_prev, t_prev = 0.0, None
        for k in range(501):
            m = plant_o.measure()
            dt = scn.plant.run.dt if t_prev is None else m.t - t_prev     # as ControlStack does
            t_prev = m.t
            for label, ob in shadows.items():
                e = ob.step(m, u_prev, dt)
                assert list(got[label][k].states) == list(e.states), (label, k)
                assert got[label][k].d2 == e.d2
            c = stack.step(m).command
            plant_o.advance(c.u)
            u_prev = c.u
    finally:
        ros.drop(n)


def test_shadow_nndob_adapts_on_the_controllers_sigma_exactly_as_the_controllers_copy(ros, tmp_path):
    """Ch. 5: the NN-DOB learns on the controller's sliding variable.  A shadow nndob node
    fed with ehs/controller_state computes bit for bit what the controller's own copy computes."""
    from ehs_msgs.msg import StateEstimate
    from ehs_ros import topics
    f = short_scenario(tmp_path, duration=0.3, name="ch5_slow_nnsmc.yaml")
    got = {"nndob": {}, "nndob_shadow": {}}
    n = ros.node("nndob_collector")
    subs = [n.create_subscription(StateEstimate, f"{topics.ESTIMATE}/{label}",
                                  lambda m, lb=label: got[lb].__setitem__(m.sample, m), topics.TELEMETRY)
            for label in got]
    try:
        obs = start_node("ehs_observers", "observer_node", f, "-r", "__node:=obs_nn", "-p", "observer.type:=nndob",
                         "-p", "name:=nndob_shadow",
                         log=tmp_path / "o.log")
        ctrl = start_node("ehs_controllers", "controller_node", f, log=tmp_path / "c.log")
        # both estimate streams matched to our readers before the plant starts the run (from our side: a
        # writer may see our reader a moment later, so the first samples may miss us - below, every
        # sample both streams hold is compared, and from sample 50 on both must hold every one)
        assert wait_for(lambda: all(s.get_publisher_count() >= 1 for s in subs), timeout=15)
        plant = start_node("ehs_plant_sim", "plant_node", f, "-p", "lockstep.wait_for_subscribers:=2",
                           log=tmp_path / "p.log")
        assert plant.wait(timeout=60) == 0, (tmp_path / "p.log").read_text()
        assert ctrl.wait(timeout=20) == 0, (tmp_path / "c.log").read_text()
        assert obs.wait(timeout=20) == 0, (tmp_path / "o.log").read_text()
        assert wait_for(lambda: all(set(range(50, 301)) <= set(v) for v in got.values()), timeout=10), \
            {k: len(v) for k, v in got.items()}
        for k in sorted(set(got["nndob"]) & set(got["nndob_shadow"])):
            a, b = got["nndob"][k], got["nndob_shadow"][k]
            assert list(a.states) == list(b.states) and a.d1 == b.d1 and a.d2 == b.d2, k
        # the adaptation really acted: d2_hat moved off zero
        assert abs(got["nndob"][300].d2) > 1.0
    finally:
        ros.drop(n)


def test_lockstep_through_the_executor_equals_the_direct_take(ros, tmp_path, monkeypatch):
    """The loop subscriptions are taken on the runner's main thread by default (ehs_ros.loopsub);
    EHS_LOOP_TAKE=executor hands them to the EventsExecutor instead: the same numbers either way."""
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.runners import run_offline
    scn = short_scenario(tmp_path, duration=0.3)
    monkeypatch.setenv("EHS_LOOP_TAKE", "executor")
    c, _ = lockstep_run(ros, scn, "executor", tmp_path, n=300)
    assert c == run_offline(load_scenario(scn)).u[:300]


def test_a_bad_loop_take_setting_is_a_configuration_error(tmp_path, monkeypatch):
    monkeypatch.setenv("EHS_LOOP_TAKE", "threads")
    p = start_node("ehs_controllers", "controller_node", short_scenario(tmp_path, duration=0.1))
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 2 and "EHS_LOOP_TAKE" in out and "valid: direct, executor" in out


def test_the_loop_subscription_is_the_nodes_own_in_the_graph(ros, tmp_path):
    """Taken directly, the command subscription is still plant_node's (ros2 topic info shows it)."""
    scn = short_scenario(tmp_path, duration=0.1)
    p = start_node("ehs_plant_sim", "plant_node", scn, "-p", "lockstep.start_timeout:=20.0",
                   log=tmp_path / "plant.log")
    probe = ros.node("graph_probe")
    try:
        def found():
            infos = probe.get_subscriptions_info_by_topic("/ehs/command")
            return [i for i in infos if i.node_name == "ehs_plant"]
        assert wait_for(lambda: bool(found()), timeout=15)
        assert str(found()[0].topic_type) == "ehs_msgs/msg/ActuatorCommand"
    finally:
        ros.drop(probe)
        p.send_signal(2)
        p.wait(timeout=20)


RUNNER_PROBE = r'''
import sys
from rclpy.node import Node
from std_msgs.msg import UInt64
from ehs_ros import topics
from ehs_ros.node import EhsNode
from ehs_ros.runner import run

class Probe(EhsNode, Node):
    def __init__(self, name):
        super().__init__(name)
        self.sub = self.create_loop_subscription(UInt64, "probe_loop", lambda m: None, topics.LOOP)
        self.create_timer(0.05, self.boom)
    def boom(self):
        raise RuntimeError("timer failed on the executor thread")
    def on_exit(self):
        print("on_exit ran", flush=True)

sys.exit(run(Probe, "runner_probe"))
'''


def test_an_exception_on_the_executor_thread_ends_the_run_through_the_safe_exit():
    """With loop subscriptions the executor serves the rest of the node on a second thread; a
    failure there must end the run like one on the main thread: exit code 3, on_exit called."""
    import subprocess
    import sys
    p = subprocess.run([sys.executable, "-c", RUNNER_PROBE], capture_output=True, text=True, timeout=60)
    out = p.stdout + p.stderr
    assert p.returncode == 3, out
    assert "timer failed on the executor thread" in out and "on_exit ran" in out


@pytest.mark.parametrize("name", ["ch6a_esmobc.yaml", "ch7_case1_deso_ofrc.yaml", "ch3_dob_bc.yaml"])
def test_lockstep_with_the_sampled_data_forms_equals_offline(ros, tmp_path, name):
    """Issue 15: the implicit-explicit observer forms (the defaults of esmo, eso_dob and dob) run in the ROS
    graph as offline, command for command; and they are really in use (the explicit forms give other
    commands)."""
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.runners import run_offline
    from ehs_tools.reproduce import explicit_forms
    scn = short_scenario(tmp_path, duration=0.5, name=name, tag=name[:4])
    s = load_scenario(scn)
    assert s.controller.observer_params.discretization == "imex"
    c, _ = lockstep_run(ros, scn, name[:4], tmp_path, n=500)
    off = run_offline(s)
    assert c == off.u[:500]
    assert run_offline(explicit_forms(s)).u[:500] != c


def test_a_lockstep_shadow_observer_that_gives_up_on_a_lost_sample_fails(ros, tmp_path):
    """A shadow observer whose run ended while sample k still waits for the command answering
    k-1 gives up after DRAIN s: in lockstep that is its own failure (exit 1, the sample named in the
    log), not a clean end - its estimate stream is incomplete (it used to exit 0)."""
    import time as _t
    from ehs_observers.observer_node import ObserverNode
    f = short_scenario(tmp_path, duration=0.5, name="ch4_slow_desmo_bc.yaml")
    node = ObserverNode("obs_giveup", cli_args=["--ros-args", "--params-file", str(f), "-p", "observer.type:=deso"])
    try:
        assert node.lockstep
        node.last_k, node.pending, node.final = 4, {6: None}, 500
        node.t_last_sample = _t.monotonic()
        node._check_done()
        assert not node.done                       # within DRAIN it still waits
        node.t_last_sample = _t.monotonic() - node.DRAIN - 0.1
        node._check_done()
        assert node.done and node.exit_code == 1
        node2 = ObserverNode("obs_complete", cli_args=["--ros-args", "--params-file", str(f), "-p", "observer.type:=deso"])
        node2.last_k, node2.final = 500, 500
        node2._check_done()
        assert node2.done and node2.exit_code == 0
        node2.destroy_node()
    finally:
        node.destroy_node()


def test_a_real_time_shadow_observer_keeps_no_per_sample_history(ros, tmp_path):
    """Issue 31: in real time the shadow observer stored every command (and controller state) by
    sample and never took them - about 3.6 M entries an hour.  Real time uses the last one held."""
    from ehs_msgs.msg import ActuatorCommand
    from ehs_observers.observer_node import ObserverNode
    f = short_scenario(tmp_path, duration=0.5, name="ch4_slow_desmo_bc.yaml")
    node = ObserverNode("obs_rt_memory", cli_args=["--ros-args", "--params-file", str(f), "-p",
                                                   "observer.type:=deso", "-p", "run.mode:=realtime"])
    try:
        assert not node.lockstep
        for k in range(2000):
            node.on_command(ActuatorCommand(sample=k, value=0.001 * k))
        assert node.cmds == {} and node.u_held == 0.001 * 1999
    finally:
        node.destroy_node()


def test_a_shadow_observer_skips_a_nan_sample_and_a_stamp_that_does_not_advance(ros, tmp_path):
    """Issue 31: one NaN sample poisoned the shadow observer's state for good, and in real time a
    stamp that did not advance (dt <= 0) divided by zero and ended the node.  The controller's input
    checks now stand in front of it: such samples are not estimated on, the estimate stays finite."""
    import math
    from ehs_msgs.msg import SensorState
    from ehs_observers.observer_node import ObserverNode
    f = short_scenario(tmp_path, duration=0.5, name="ch4_slow_desmo_bc.yaml")
    node = ObserverNode("obs_guarded", cli_args=["--ros-args", "--params-file", str(f), "-p", "observer.type:=eso",
                                                 "-p", "run.mode:=realtime", "-p", "guard.latch:=false"])
    out = []
    node.pub.publish = out.append
    try:
        def sample(k, t, angle):
            m = SensorState(sample=k, angle=angle, angle_valid=True, p1=1e6, p2=1e6, p1_valid=True, p2_valid=True)
            m.header.stamp.sec, m.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
            return m
        node.on_sensor(sample(0, 100.000, 0.01))
        node.on_sensor(sample(1, 100.001, math.nan))          # NaN: not estimated on
        node.on_sensor(sample(2, 100.002, 0.011))
        node.on_sensor(sample(3, 100.002, 0.012))             # the same stamp as sample 2: dt = 0
        node.on_sensor(sample(4, 100.003, 0.013))
        assert [e.sample for e in out] == [0, 2, 4] and node.rejected == 2
        assert all(math.isfinite(x) for e in out for x in e.states)
    finally:
        node.destroy_node()


def test_a_node_built_in_process_takes_its_own_command_line_as_the_executable_does(ros, tmp_path):
    """Issue 31: ParamBinder read the process's sys.argv, not the node's own arguments: in-process,
    a node-specific value of the parameter file beat the node's `-p` (the executable lets -p win)."""
    from conftest import write_doc
    from ehs_observers.observer_node import ObserverNode
    f = short_scenario(tmp_path, duration=0.5, name="ch4_slow_desmo_bc.yaml")
    own = write_doc({"obs_argv": {"ros__parameters": {"observer": {"type": "eso", "params": {"omega": 100.0}}}}},
                    tmp_path / "own.yaml")
    node = ObserverNode("obs_argv", cli_args=["--ros-args", "--params-file", str(f), "--params-file", str(own),
                                              "-p", "observer.params.omega:=600.0"])
    try:
        assert node.cfg.observer_type == "eso" and node.cfg.observer_params.omega == 600.0
    finally:
        node.destroy_node()
