"""Rule 2: a parameter that `ros2 param set` accepts takes effect at the next sample, in every node
and in rt_loop; one that cannot change is read-only and refused with a reason.

The general check drives the real node classes in this process: for every live parameter of the
controller and of the plant, a change through the node's parameter service before the next sample
must act exactly like the same value given in the parameter file (apply == configure), and must
change what the node computes - else the parameter is listed below as inert in that scenario,
with the reason.  Before issue 14 the controller applied only its gains: output.limit, the guard,
the observer's gains and the nominal model were accepted and never applied."""
import math

import pytest

from conftest import SCENARIOS as DIR
from ehs_core.signals import Measurement

N = 400                 # samples per run
FAULT_AT = 300          # a NaN angle here: the latch and the safe value have something to act on

# parameters that cannot change what step()/read() compute in these runs, and why
INERT = {
    "guard.max_age": "real time only (the age of a sample; tests/safety/test_guard.py)",
    "guard.sensor_timeout": "acts on /diagnostics (tests/safety/test_guard.py)",
    "guard.use_pressures": "the pressures are checked anyway: the controller or the observer reads them",
    # PID (ch5_slow_pid) reads no pressures and the scenario has use_pressures: false
    "guard.pressure_min": "pressures unchecked: nothing reads them and use_pressures is false (a live change too)",
    "guard.pressure_max": "pressures unchecked: nothing reads them and use_pressures is false (a live change too)",
    # live, and acting as soon as the friction they shape is there (tau_c or tau_s > 0, a live change too)
    "model.params.omega_s": "the Stribeck velocity, in a set without Stribeck friction (tau_s = 0)",
    "model.params.c_f": "the tanh slope of the friction sign, in a set without Coulomb friction (tau_c = 0)",
    "model.params.V_min_frac": "no chamber nears its volume floor in this run",
    "controller.params.antiwindup": "the output never saturates in this run",
    "controller.params.kt": "acts only with antiwindup: back_calculation (a live change too)",
}


def _value_text(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value_text(x) for x in v) + "]"
    return repr(v) if isinstance(v, float) else str(v)


def _ros_value(spec, v):
    from rclpy.parameter import Parameter
    from ehs_ros.param_binder import _ros_type
    return Parameter(spec.name, _ros_type(spec), list(v) if isinstance(v, tuple) else v)


def candidates(spec, data: dict):
    """Values to try for a parameter: around its value, at its bounds, and (for the guard) at the
    measured values, so that a limit meets the data."""
    v = spec.default
    if spec.type is bool:
        return [not v]
    if spec.choices:
        return [c for c in spec.choices if c != v]
    if isinstance(v, tuple):
        return [tuple(x * 1.5 for x in v), tuple(x * 0.5 for x in v)]
    lo = -math.inf if spec.lo is None else spec.lo
    hi = math.inf if spec.hi is None else spec.hi
    raw = [v * 0.5, v * 1.5, v * 1.1, v + 1.0, v - 1.0, v * 10.0, v * 0.1]
    key = spec.name.rsplit(".", 1)[-1]
    raw = list(data.get(key, [])) + raw
    out = []
    for c in raw:
        c = int(round(c)) if spec.type is int else float(c)
        ok_lo = c > lo if spec.lo_open else c >= lo
        ok_hi = c < hi if spec.hi_open else c <= hi
        if ok_lo and ok_hi and c != v and c not in out:
            out.append(c)
    return out


# ------------------------------------------------------------------------------------- controller
def _measurements(scn_file):
    """The plant's samples of an offline run (a NaN angle at FAULT_AT)."""
    import dataclasses

    from ehs_runtime.plant import PlantSimulator
    from ehs_runtime.scenario import load_scenario
    from ehs_runtime.stack import ControlStack
    scn = load_scenario(scn_file)
    plant, stack = PlantSimulator(scn.plant), ControlStack(scn.controller)
    ms = []
    for k in range(N):
        m = plant.measure()
        ms.append(dataclasses.replace(m, angle=math.nan) if k == FAULT_AT else m)
        plant.advance(stack.step(m).command.u)
    return ms


def _guard_data(ms):
    good = [m for m in ms if math.isfinite(m.angle)]
    a = sorted(m.angle for m in good)
    p = sorted(min(m.p1, m.p2) for m in good) + sorted(max(m.p1, m.p2) for m in good)
    q = lambda xs, f: xs[int(f * (len(xs) - 1))]          # noqa: E731
    return {"angle_max": [q(a, 0.5)], "angle_min": [q(a, 0.5)], "pressure_max": [q(sorted(p), 0.5)],
            "pressure_min": [q(sorted(p), 0.5)]}


def _controller_run(in_process, scn_file, ms, ros_args=(), change=None):
    from ehs_controllers.controller_node import ControllerNode
    node = in_process(ControllerNode, scn_file, *ros_args, composed=True)
    if change is not None:
        r = node.set_parameters([change])[0]
        assert r.successful, (change.name, r.reason)
    out = []
    for m in ms:
        c = node.step(m).command
        out.append((c.u, c.safe))
    return node, out


@pytest.mark.parametrize("scenario", ["ch4_slow_desmo_bc.yaml", "ch6a_esmobc.yaml", "ch5_slow_pid.yaml",
                                      "ch3_dob_bc.yaml"])
def test_every_live_controller_parameter_takes_effect_at_the_next_sample(in_process, tmp_path, scenario):
    from conftest import short_scenario
    scn_file = short_scenario(tmp_path, duration=N / 1000.0, name=scenario)
    ms = _measurements(scn_file)
    data = _guard_data(ms)
    base_node, base = _controller_run(in_process, scn_file, ms)
    u = sorted(abs(x) for x, _ in base)
    data["limit"] = [u[len(u) // 2], u[len(u) // 10]]              # output limits that saturate this run
    live = [s for s in base_node.binder.specs.values() if s.runtime]
    assert len(live) > 10
    inert, tried = [], 0
    for spec in live:
        for v in candidates(spec, data):
            _n, twin = _controller_run(in_process, scn_file, ms,
                                       ("-p", f"ehs_controller:{spec.name}:={_value_text(v)}"))
            if repr(twin) == repr(base):                   # repr: a NaN equals a NaN
                continue                                   # this value does not change this run
            _n, applied = _controller_run(in_process, scn_file, ms, change=_ros_value(spec, v))
            assert repr(applied) == repr(twin), f"{spec.name} = {v}: accepted, but not applied as configured"
            tried += 1
            break
        else:
            inert.append(spec.name)
    unexplained = [n for n in inert if n not in INERT]
    assert not unexplained, f"live parameters that change nothing in {scenario}: {unexplained}"
    assert tried >= len(live) - len(INERT)


def test_read_only_parameters_are_refused_with_a_reason(in_process):
    from rclpy.parameter import Parameter

    from ehs_controllers.controller_node import ControllerNode
    from ehs_plant_sim.plant_node import PlantNode
    c = in_process(ControllerNode, DIR / "ch4_slow_desmo_bc.yaml", composed=True)
    for name, value in (("controller.type", "pid"), ("run.dt", 0.002), ("trajectory.amplitude", 30.0),
                        ("model.param_set", "table_5_1"), ("observer.type", "eso")):
        spec = c.binder.specs[name]
        assert not spec.runtime, name
        r = c.set_parameters([Parameter(name, value=value)])[0]
        assert not r.successful and r.reason, (name, r.reason)
    p = in_process(PlantNode, DIR / "ch6a_esmobc.yaml", composed=True)
    for name, value in (("plant.initial_angle", 0.2), ("lockstep.start_timeout", 5.0),
                        ("model.params.m_load", 3.0),                 # not in the reduced model (2.15)
                        ("sensors.encoder.direction", -1.0)):         # a calibration
        r = p.set_parameters([Parameter(name, value=value)])[0]
        assert not r.successful and r.reason, (name, r.reason)


# ------------------------------------------------------------------------------------------ plant
def _plant_run(in_process, scn_file, ros_args=(), change=None, lim=None, x0=None):
    """``x0``: start from this state (a live change keeps the plant's state: an initial state shaped by the
    changed parameter - the EHA's gravity-holding pressures - is the configured twin's)."""
    from ehs_plant_sim.plant_node import PlantNode
    node = in_process(PlantNode, scn_file, *ros_args, composed=True)
    if change is not None:
        r = node.set_parameters([change])[0]
        assert r.successful, (change.name, r.reason)
    if x0 is not None:
        node.sim.x = x0
    lim = node.sim.limits.hi if lim is None else lim          # the same commands in every run
    out = []
    for k in range(N):
        m = node.read()
        tr = node.sim.truth()
        out.append((m.angle, m.p1, m.p2, tr.d1, tr.d2))
        node.write(0.9 * lim * math.sin(2 * math.pi * k / 100.0), m)
    return node, out


PLANT_PROTOCOL = {"lockstep.resend_timeout", "lockstep.max_resends", "lockstep.truth_every",
                  "lockstep.joint_state_every", "lockstep.clock", "lockstep.max_recorder_lag",
                  "lockstep.command_timeout"}
PLANT_INERT = {
    "plant.params.P_tank": "no chamber falls below the tank pressure in this run",
    "plant.params.K_check": "no chamber falls below the tank pressure in this run",
    "plant.params.P_relief": "no chamber reaches the relief setting in this run",
    "plant.params.K_relief": "no chamber reaches the relief setting in this run",
    "plant.params.po_lock_speed": "the pilot-operated valves are off (0) in this set",
    "plant.params.C_At_frac": "matters only while the pilot-operated valves are closed",
    "plant.params.motor_accel_max": "no motor lag in this set (motor_tc = 0)",
    "plant.params.V_min_frac": "no chamber nears its volume floor in this run",
    "model.params.V_min_frac": "no chamber nears its volume floor in this run",
    "sensors.pressure.bits": "a change below the noise in 400 samples",
}


@pytest.mark.parametrize("scenario", ["ch6a_esmobc.yaml", "ch5_slow_pid.yaml"])
def test_every_live_plant_parameter_takes_effect_at_the_next_sample(in_process, tmp_path, scenario):
    from conftest import short_scenario

    def edit(doc):             # pressure sensors and every disturbance channel on: their parameters act only then
        sec = doc["ehs_plant"]["ros__parameters"]
        sec.setdefault("sensors", {})["pressure"] = {"enabled": True, "noise_std": 2.0e4}
        dist = sec.setdefault("disturbance", {})
        for ch in ("d1", "d2", "tau"):
            if not dist.get(ch, {}).get("amplitude"):
                dist[ch] = {"amplitude": 1.0, "omega": 20.0, "phase": 0.3, "t_start": 0.1}
    scn_file = short_scenario(tmp_path, duration=N / 1000.0, name=scenario, edit=edit)
    base_node, base = _plant_run(in_process, scn_file)
    lim = base_node.sim.limits.hi
    live = [s for s in base_node.binder.specs.values() if s.runtime and s.name not in PLANT_PROTOCOL]
    inert = []
    for spec in live:
        for v in candidates(spec, {"input_limit": [0.5 * lim]}):
            tn, twin = _plant_run(in_process, scn_file, ("-p", f"ehs_plant:{spec.name}:={_value_text(v)}"), lim=lim)
            if repr(twin) == repr(base):
                continue
            _n, applied = _plant_run(in_process, scn_file, change=_ros_value(spec, v), lim=lim,
                                     x0=tn.sim.x0)
            assert repr(applied) == repr(twin), f"{spec.name} = {v}: accepted, but not applied as configured"
            break
        else:
            inert.append(spec.name)
    unexplained = [n for n in inert if n not in PLANT_INERT]
    assert not unexplained, f"live plant parameters that change nothing in {scenario}: {unexplained}"


def test_the_plant_applies_its_lockstep_protocol_parameters(in_process):
    """truth_every and joint_state_every change what the plant publishes, from the next sample."""
    import rclpy
    from rclpy.parameter import Parameter

    from ehs_msgs.msg import PlantTruth
    from ehs_plant_sim.plant_node import PlantNode
    from ehs_ros import topics
    from sensor_msgs.msg import JointState
    p = in_process(PlantNode, DIR / "ch5_slow_pid.yaml", composed=True)
    sink = rclpy.create_node("sink", context=p.context)
    sink.create_subscription(PlantTruth, topics.TRUTH, lambda m: None, topics.TELEMETRY)
    sink.create_subscription(JointState, topics.JOINT_STATES, lambda m: None, topics.TELEMETRY)
    import time
    t0 = time.monotonic()
    while (p.pub_truth.get_subscription_count() == 0 or p.pub_js.get_subscription_count() == 0) \
            and time.monotonic() - t0 < 20:
        time.sleep(0.01)
    sent = {"truth": 0, "js": 0}
    p.pub_truth.publish = lambda m: sent.__setitem__("truth", sent["truth"] + 1)
    p.pub_js.publish = lambda m: sent.__setitem__("js", sent["js"] + 1)

    def run(n):
        before = dict(sent)
        for _ in range(n):
            m = p.read()
            p.publish_telemetry(m, sensor=False)
            p.write(0.0, m)
        return sent["truth"] - before["truth"], sent["js"] - before["js"]
    assert run(100) == (100, 100)
    assert p.set_parameters([Parameter("lockstep.truth_every", value=10),
                             Parameter("lockstep.joint_state_every", value=0)])[0].successful
    assert run(100) == (10, 0)
    sink.destroy_node()


# ------------------------------------------------------------------------------ bridge, rt_loop
def test_the_bridge_applies_its_safety_limits_from_the_next_frame(in_process, tmp_path):
    """safety.angle_max lowered below the actuator's angle trips the bridge at the next frame (before
    issue 14 the bridge's safety.* were accepted and never applied)."""
    import time
    import uuid

    import can
    from rclpy.parameter import Parameter

    from conftest import load_doc, write_doc
    from ehs_hw_bridge.bridge_node import BridgeNode
    doc = load_doc("bench_ch6a_esmobc.yaml")
    channel = f"bridge_{uuid.uuid4().hex[:8]}"
    doc["ehs_bridge"]["ros__parameters"]["can"] = {"interface": "virtual", "channel": channel}
    f = write_doc(doc, tmp_path / "b.yaml")
    from ehs_hw_bridge.board_model import SteppedBoard
    b = in_process(BridgeNode, f, composed=True)
    board = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    fw = SteppedBoard(board)                        # the firmware's board on a rig held still
    b.trigger_configure()
    b.trigger_activate()

    def sample(k, angle):
        fw.rig.angle_rad = angle
        fw.sample()
        return b.read(time.monotonic() + 1.0)
    try:
        for k in range(5):
            assert sample(k, 0.5) is not None
            b.write(0.0, None)
        assert b.io.core.state == "active"
        assert b.set_parameters([Parameter("safety.angle_max", value=0.4)])[0].successful
        sample(5, 0.5)
        assert b.io.core.state == "fault" and "angle limit" in b.io.core.fault and "0.4" in b.io.core.fault
    finally:
        board.shutdown()


@pytest.mark.ros
def test_rt_loop_applies_its_live_parameters_set_through_ros(ros, tmp_path):
    """ehs_rt's telemetry budget and diagnostic thresholds, set with ``set_parameters`` on a running
    rt_loop (as ``ros2 param set`` does), act from the next executor slot, and back again (before issue 14
    the loop kept its first values; the old form of this test called loop.apply by hand and counted on
    the VM not stalling).  Each effect is an event the test waits for: telemetry skipped in a diagnostic
    window and the stream stopping, the stream resuming, the loop's diagnostic level following the
    thresholds both ways."""
    import subprocess

    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from conftest import start_rt_loop_sim, stop_all, wait_for
    from ehs_msgs.msg import ControllerState
    from ehs_ros import topics
    log = tmp_path / "rt.log"
    p = start_rt_loop_sim(log, 20.0)
    n = ros.node("rt_live_params")
    got, windows = [], []
    n.create_subscription(ControllerState, topics.CONTROLLER_STATE, lambda m: got.append(m.sample), topics.TELEMETRY)
    n.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: windows.extend(
        {kv.key: kv.value for kv in st.values} | {"level": int.from_bytes(st.level, "little")
                                                  if isinstance(st.level, bytes) else int(st.level)}
        for st in m.status if st.name == "ehs_rt: loop"), 10)

    def set_(**values):
        fut = pc.set_parameters([Parameter(k.replace("__", "."), value=v) for k, v in values.items()])
        assert wait_for(fut.done, timeout=20), "set_parameters not answered"
        assert all(r.successful for r in fut.result().results), [r.reason for r in fut.result().results]
        return len(windows)

    try:
        assert wait_for(lambda: len(got) > 200 and windows, timeout=40), (len(got), log.read_text()[-2000:])
        pc = AsyncParameterClient(n, "/ehs_rt")
        assert pc.wait_for_services(timeout_sec=10)

        # 1. no telemetry budget: every tick's telemetry is skipped - a whole window's worth - and the
        #    stream stops (a sample published after the change is at most the few already in flight)
        skipped0 = int(windows[-1]["telemetry_skipped"])
        w0 = set_(telemetry_budget_us=0.0)
        k_set = got[-1]
        assert wait_for(lambda: len(windows) > w0 + 1 and
                        int(windows[-1]["telemetry_skipped"]) - skipped0 >= 900, timeout=20), windows[-3:]
        late = [k for k in got if k > k_set + 500]
        assert not late, (k_set, late[:5])
        # 2. the budget back: the stream resumes
        k_off = max(got)
        set_(telemetry_budget_us=500.0)
        assert wait_for(lambda: got[-1] > k_off + 1000, timeout=20), (k_off, got[-1])

        # 3. thresholds no stall of this VM reaches: the next window is OK; a warn threshold of 0: WARN
        w1 = set_(thresholds__jitter_warn_us=1.0e6, thresholds__jitter_error_us=1.0e6, thresholds__miss_warn_pct=100.0,
                  thresholds__miss_error_pct=100.0, thresholds__exec_warn_us=1.0e6)
        assert wait_for(lambda: any(w["level"] == 0 for w in windows[w1 + 1:]), timeout=20), windows[w1:]
        w2 = set_(thresholds__exec_warn_us=0.0)
        assert wait_for(lambda: any(w["level"] == 1 for w in windows[w2 + 1:]), timeout=20), windows[w2:]
        assert all(w["level"] != 0 for w in windows[w2 + 1:]), windows[w2:]
    finally:
        ros.drop(n)
        stop_all(p)
    assert "parameters updated" in log.read_text()


def test_every_gain_has_a_finite_upper_bound():
    """Issue 36, item 11: on 7ac98a3 ``ros2 param set /ehs_controller controller.params.k1 1.0e+12`` was
    accepted (k1's range was (0, inf)).  Every live numeric parameter of every registered controller and
    observer has a finite upper bound (its reason: docs/parameters.md, "Upper bounds of the gains")."""
    import dataclasses
    import math

    from ehs_core.registry import CONTROLLERS, OBSERVERS
    unbounded = []
    for reg in (CONTROLLERS, OBSERVERS):
        for name in reg.names():
            params = getattr(reg.resolve(name), "Params", None)
            for f in dataclasses.fields(params) if params is not None else ():
                m = f.metadata
                if m and m.get("runtime", True) and not m.get("choices") and f.type in (float, int, "float", "int"):
                    if m.get("hi") is None or not math.isfinite(m["hi"]):
                        unbounded.append(f"{name}.{f.name}")
    assert not unbounded, unbounded


def test_a_gain_beyond_its_bound_is_refused_and_the_gain_kept(in_process):
    import math

    from rclpy.parameter import Parameter

    from ehs_controllers.controller_node import ControllerNode
    c = in_process(ControllerNode, DIR / "ch4_slow_desmo_bc.yaml", composed=True)
    name = "controller.params.k1"
    before = c.get_parameter(name).value
    for bad in (1.0e12, math.nan, math.inf):
        r = c.set_parameters([Parameter(name, value=bad)])[0]
        assert not r.successful and r.reason, (bad, r.reason)
        assert c.get_parameter(name).value == before
    assert c.set_parameters([Parameter(name, value=before * 2)])[0].successful     # inside: taken
