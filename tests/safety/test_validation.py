"""Rule 1: nothing absurd gets in.  Every parameter is finite, limits have sane bounds, and every bad
experiment file is one line naming the field (exit 2), never a traceback."""
import dataclasses
import math
import subprocess
import sys

import pytest

from conftest import load_doc, write_doc
from ehs_core.params import ConfigError
from ehs_core.schema import controller_config, controller_specs, plant_config, plant_specs
from ehs_runtime.scenario import load_scenario, node_parameters

SCENARIOS = ("ch4_slow_desmo_bc.yaml", "ch6a_esmobc.yaml", "ch5_slow_nnsmc.yaml")


def _set(nested: dict, dotted: str, value):
    parts = dotted.split(".")
    for p in parts[:-1]:
        nested = nested.setdefault(p, {})
    nested[parts[-1]] = value


def _float_params(specs_):
    return [s.name for s in specs_ if s.type is float]


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("bad", [math.inf, -math.inf, math.nan])
def test_every_float_parameter_of_plant_and_controller_refuses_non_finite_values(name, bad):
    """The general rule, over every float parameter a scenario declares (gains, limits, safe values,
    physical parameters, disturbance amplitudes, noise, timeouts)."""
    doc = load_doc(name)
    accepted = []
    for node, build, make_specs in (("ehs_plant", plant_config, plant_specs),
                                    ("ehs_controller", controller_config, controller_specs)):
        base = node_parameters(doc, node)
        cfg = build(base)
        names = _float_params(make_specs(cfg))
        assert len(names) > 20
        for pname in names:
            d = node_parameters(doc, node)
            _set(d, pname, bad)
            try:
                build(d)
            except ConfigError as e:
                assert pname in str(e) or pname.split(".")[-1] in str(e), (pname, str(e))
                continue
            accepted.append(f"{node}:{pname}")
    assert not accepted, f"accepted {bad}: {accepted}"


def _config(build, node, name, over):
    d = node_parameters(load_doc(name), node)
    for k, v in over.items():
        _set(d, k, v)
    return build(d)


def _controller(name, **over):
    return _config(controller_config, "ehs_controller", name, over)


def _plant(name, **over):
    return _config(plant_config, "ehs_plant", name, over)


@pytest.mark.parametrize("scenario, key, value, message", [
    ("ch4_slow_desmo_bc.yaml", "output.limit", 12.0, "within the actuator's range 10"),      # valve: +/-10 V
    ("ch6a_esmobc.yaml", "output.limit", 400.0, "within the actuator's range 314"),          # omega_max
    ("ch4_slow_desmo_bc.yaml", "output.safe_value", 1e9, "must lie within"),
    ("ch4_slow_desmo_bc.yaml", "output.safe_value", 10.5, r"within the output limit \+/-10"),  # limit 0 = 10 V
    ("ch6a_esmobc.yaml", "guard.angle_max", math.inf, "finite"),
    ("ch6a_esmobc.yaml", "guard.angle_max", 1e9, "must be in"),
    ("ch6a_esmobc.yaml", "guard.angle_min", 7.0, "must exceed angle_min"),
    ("ch6a_esmobc.yaml", "controller.params.k1", math.inf, "finite"),
    ("ch4_slow_desmo_bc.yaml", "model.params.beta_e", math.inf, "finite"),
    ("ch4_slow_desmo_bc.yaml", "trajectory.amplitude", 30.0, "preset 'ch4_slow' fixes the shape"),
])
def test_controller_limits_have_sane_bounds(scenario, key, value, message):
    with pytest.raises(ConfigError, match=message):
        _controller(scenario, **{key: value})


def test_the_guard_range_must_meet_the_stroke():
    """The EHA's stroke is where a chamber volume reaches zero: (-V01/D_A, V02/D_A) = (-2.14, 3.88) rad."""
    with pytest.raises(ConfigError, match="outside the actuator's stroke"):
        _controller("ch6a_esmobc.yaml", **{"guard.angle_min": 4.0, "guard.angle_max": 5.0})
    c = _controller("ch6a_esmobc.yaml")
    from ehs_runtime.stack import ControlStack
    g = ControlStack(c).guard
    assert g.angle_hi == pytest.approx(2.27e-5 / 5.8442e-6) and g.angle_lo == pytest.approx(-1.25e-5 / 5.8442e-6)


@pytest.mark.parametrize("key, value, message", [
    ("plant.params.beta_e", math.inf, "finite"),
    ("plant.input_limit", 500.0, "within the actuator's range 314"),
    ("plant.initial_angle", 5.0, "inside the actuator's stroke"),
    ("disturbance.tau.amplitude", math.nan, "NaN"),
    ("sensors.pressure.noise_std", 1e12, "must be in"),
    ("lockstep.command_timeout", 60.0, "must be in"),
])
def test_plant_limits_have_sane_bounds(key, value, message):
    with pytest.raises(ConfigError, match=message):
        _plant("ch6a_esmobc.yaml", **{key: value})


@pytest.mark.parametrize("key, value, message", [
    ("safety.pressure_max", 3.0e7, "inside the transmitters' range"),
    ("safety.angle_max", 5.0, "the actuator's stroke"),
    ("safety.angle_min", -1e9, "must be in"),
    ("safety.command_timeout", math.inf, "finite"),
    ("safety.sensor_timeout", 60.0, "must be in"),
    ("safety.heartbeat_period", 0.5, "must be in"),          # the board stops after 200 ms without one
    ("md03.gain", math.inf, "finite"),
])
def test_bridge_limits_have_sane_bounds(key, value, message):
    from ehs_hw_bridge.bridge_config import bridge_config
    doc = load_doc("bench_ch6a_esmobc.yaml")
    d = node_parameters(doc, "ehs_bridge")
    _set(d, key, value)
    with pytest.raises(ConfigError, match=message):
        bridge_config(d)


def test_an_infinite_gain_through_ros2_param_set_is_refused(in_process, tmp_path):
    from rclpy.parameter import Parameter

    from ehs_controllers.controller_node import ControllerNode
    from conftest import SCENARIOS as DIR
    node = in_process(ControllerNode, DIR / "ch5_slow_pid.yaml", composed=True)
    for value in (math.inf, math.nan, -1.0):
        r = node.set_parameters([Parameter("controller.params.kp", Parameter.Type.DOUBLE, value)])[0]
        assert not r.successful and "controller.params.kp" in r.reason, (value, r.reason)
    assert node.stack.controller.p.kp == 750.0
    r = node.set_parameters([Parameter("output.safe_value", Parameter.Type.DOUBLE, 1e9)])[0]
    assert not r.successful and "safe_value" in r.reason


# ------------------------------------------------------------------------------ experiment files
def _experiment(tmp_path, body: str, *args):
    f = tmp_path / "exp.yaml"
    f.write_text(body)
    r = subprocess.run([sys.executable, "-m", "ehs_tools.cli", "experiment", str(f), "--out",
                        str(tmp_path / "out"), *args], capture_output=True, text=True, timeout=120)
    return r


GOOD_RUN = "  runs:\n    - {label: A, scenario: scenarios/ch4_slow_desmo_bc.yaml}\n"


@pytest.mark.parametrize("case, body, field", [
    ("duration is text", "experiment:\n  duration: ten\n" + GOOD_RUN, "experiment.duration"),
    ("duration negative", "experiment:\n  duration: -3\n" + GOOD_RUN, "experiment.duration"),
    ("duration infinite", "experiment:\n  duration: .inf\n" + GOOD_RUN, "experiment.duration"),
    ("window of text", "experiment:\n  windows: [[a, 2]]\n" + GOOD_RUN, "experiment.windows[0]"),
    ("window not pairs", "experiment:\n  windows: [1, 2]\n" + GOOD_RUN, "experiment.windows[0]"),
    ("window backwards", "experiment:\n  windows: [[5, 2]]\n" + GOOD_RUN, "experiment.windows[0]"),
    ("window after the run", "experiment:\n  duration: 5\n  windows: [[1, 9]]\n" + GOOD_RUN,
     "experiment.windows[0]"),
    ("no runs", "experiment:\n  runs: []\n", "experiment.runs"),
    ("runs not a list", "experiment:\n  runs: {a: 1}\n", "experiment.runs"),
    ("run without label", "experiment:\n  runs:\n    - {scenario: scenarios/ch4_slow_desmo_bc.yaml}\n",
     "experiment.runs[0]"),
    ("empty label", "experiment:\n  runs:\n    - {label: '', scenario: scenarios/ch4_slow_desmo_bc.yaml}\n",
     "experiment.runs[0].label"),
    ("no scenario", "experiment:\n  runs:\n    - {label: A}\n", "experiment.runs[0].scenario"),
    ("scenario is a number", "experiment:\n  runs:\n    - {label: A, scenario: 7}\n", "experiment.runs[0].scenario"),
    ("missing scenario file", "experiment:\n  runs:\n    - {label: A, scenario: scenarios/none.yaml}\n",
     "experiment.runs[0].scenario"),
    ("controller not a mapping", "experiment:\n  scenario: scenarios/ch4_slow_desmo_bc.yaml\n  runs:\n"
     "    - {label: A, controller: pid}\n", "experiment.runs[0].controller"),
    ("unknown semantics", "experiment:\n  semantics: fast\n" + GOOD_RUN, "experiment.semantics"),
    ("storage", "experiment:\n  storage: zip\n" + GOOD_RUN, "experiment.storage"),
    ("bad gain in a run", "experiment:\n  scenario: scenarios/ch4_slow_desmo_bc.yaml\n  runs:\n"
     "    - {label: A, controller: {params: {k1: .inf}}}\n", "controller.params.k1"),
    ("not YAML", "experiment: [\n", "not valid YAML"),
    ("no experiment mapping", "runs: 3\n", "experiment"),
])
def test_every_bad_experiment_file_is_one_line_naming_the_field(tmp_path, case, body, field):
    r = _experiment(tmp_path, body)
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    assert r.returncode == 2, (case, r.stderr[-2000:])
    assert "Traceback" not in r.stderr, (case, r.stderr[-2000:])
    assert lines[-1].startswith("ehs experiment:") and field in lines[-1], (case, lines[-1])
    assert not (tmp_path / "out" / "bags").exists()              # nothing ran


@pytest.mark.parametrize("content", ["", "# only a comment\n", "just text\n", "a: [1, 2\n", "/**: 3\n"])
def test_a_run_whose_scenario_is_empty_or_malformed_is_named(tmp_path, content):
    (tmp_path / "bad_scenario.yaml").write_text(content)
    r = _experiment(tmp_path, f"experiment:\n  runs:\n    - {{label: A, scenario: {tmp_path / 'bad_scenario.yaml'}}}\n")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert "experiment.runs[0].scenario" in r.stderr.strip().splitlines()[-1]


def test_an_unwritable_output_folder_is_named(tmp_path):
    f = tmp_path / "exp.yaml"
    f.write_text("experiment:\n  duration: 1.0\n" + GOOD_RUN)
    for out in ("/proc/ehs_report", str(f / "sub")):            # /proc refuses even root; a file is no folder
        r = subprocess.run([sys.executable, "-m", "ehs_tools.cli", "experiment", str(f), "--out", out],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
        assert "--out" in r.stderr and "cannot write the report folder" in r.stderr
