"""The same nodes drive the pump: the model decides the output kind and limit."""
import copy

from conftest import load_doc
from ehs_core.schema import controller_config, plant_config
from ehs_runtime.scenario import node_parameters
from ehs_runtime.plant import PlantSimulator
from ehs_runtime.stack import ControlStack


def eha_doc():
    doc = copy.deepcopy(load_doc("ch5_slow_pid.yaml"))
    doc["/**"]["ros__parameters"]["model"] = {"type": "eha", "param_set": "table_6_1"}
    doc["ehs_plant"]["ros__parameters"]["plant"] = {"param_set": "table_6_1", "substeps": 8,
                                                    "params": {"m_load": 10.0}}
    doc["ehs_plant"]["ros__parameters"]["disturbance"] = {}
    doc["ehs_controller"]["ros__parameters"]["trajectory"] = {"type": "ch7_case1"}
    return doc


def test_eha_controller_outputs_pump_speed_with_the_speed_limit():
    cc = controller_config(node_parameters(eha_doc(), "ehs_controller"))
    assert cc.input_kind == "pump_speed"
    assert cc.output_limit == 314.0
    stack = ControlStack(cc)
    pc = plant_config(node_parameters(eha_doc(), "ehs_plant"))
    plant = PlantSimulator(pc)
    assert plant.model.J_total > plant.model.params.J_A      # the drum load adds inertia
    for _ in range(50):
        out = stack.step(plant.measure())
        assert abs(out.command.u) <= 314.0
        plant.advance(out.command.u)
    tr = plant.truth()
    assert tr.model == "eha" and len(tr.states) == 5
