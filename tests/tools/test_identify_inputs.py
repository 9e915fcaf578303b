"""./ehs identify's inputs and its verdict (issue 30), without a fit: a bag of another plant is refused
with exit 2 naming the mismatch; samples answered in the safe state are left out and counted by reason;
a set headed NOT IDENTIFIED is refused by param_set unless its section accepts it."""
import json
import math

import pytest
import yaml

from ehs_core.params import ConfigError


def _bag(path, n=3000, safe_from=None, mode=1, parameters=None):
    """A bag of an ehs run as the recorder writes it: controller state, sensors and commands per sample;
    from ``safe_from`` on the controller answers in its safe state (a latched guard)."""
    from rclpy.serialization import serialize_message

    from ehs_msgs.msg import ActuatorCommand, ControllerState, SensorState
    from ehs_record import bagio
    from ehs_record.bagwriter import BagWriter
    ts = bagio.typestore()
    w = BagWriter(path, "mcap")
    if parameters is not None:
        w.set_custom_data("ehs.parameters", json.dumps(parameters))
    w.open()
    cs = w.add_connection("/ehs/controller_state", "ehs_msgs/msg/ControllerState", ts)
    ss = w.add_connection("/ehs/sensor_state", "ehs_msgs/msg/SensorState", ts)
    cc = w.add_connection("/ehs/command", "ehs_msgs/msg/ActuatorCommand", ts)
    for k in range(n):
        t = k * 1e-3
        stamp = 1_000_000_000 + k * 1_000_000
        s = SensorState(sample=k, angle=0.1 + 0.05 * math.sin(6.0 * t), p1=4.0e6 + 1e5 * math.sin(9.0 * t),
                        p2=3.0e6, angle_valid=True, p1_valid=True, p2_valid=True)
        s.header.stamp.sec, s.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        safe = safe_from is not None and k >= safe_from
        c = ControllerState(sample=k, controller="dsc", command=0.0 if safe else 50.0 * math.sin(7.0 * t),
                            safe_state=safe, reason=f"latched: sample {safe_from}: angle out of range" if safe else "")
        c.command_raw = c.command
        c.header.stamp = s.header.stamp
        a = ActuatorCommand(sample=k, mode=mode, value=c.command)
        for conn, msg in ((ss, s), (cs, c), (cc, a)):
            w.write(conn, stamp, serialize_message(msg))
    w.close()
    return path


def test_a_bag_of_another_plant_exits_2_naming_the_mismatch(tmp_path, capsys):
    """Issue 30: a valve bag identified with --model eha (or the reverse) exited 0 and wrote a set headed
    IDENTIFIED.  Known from the bag's scenario (an ehs bag) or from its commands' mode (any bag)."""
    from ehs_tools import identify
    valve = _bag(tmp_path / "valve", n=500, parameters={"plant": {"true": {"type": "valve"}}})
    stock = _bag(tmp_path / "stock", n=500, mode=0)                 # no scenario: the commands say valve voltage
    eha = _bag(tmp_path / "eha", n=500, mode=1)
    for bag, model, what in ((valve, "eha", "scenario's model"), (stock, "eha", "valve voltage"),
                             (eha, "valve", "pump speed")):
        out = tmp_path / f"{bag.name}_{model}.yaml"
        code = identify.main([str(bag), "--out", str(out), "--model", model])
        err = capsys.readouterr().err
        other = "valve" if model == "eha" else "eha"
        assert code == 2 and f"a bag of the {other} plant" in err and what in err, (code, err)
        assert not out.exists()
    code = identify.main([str(tmp_path / "nobag"), "--out", str(tmp_path / "n.yaml")])
    assert code == 2 and "no such bag" in capsys.readouterr().err       # bad input: 2, as every bad input
    for opt, v in (("--ftol", "0"), ("--xtol", "=-1e-8"), ("--gtol", "nan"), ("--ftol", "1"), ("--max-nfev", "0"),
                   ("--skip", "=-1"), ("--segments", "10,x"), ("--segments", "1"), ("--mechanics-start", "valve")):
        args = ([opt + v] if v.startswith("=") else ["--mechanics-start", "--model", v] if opt == "--mechanics-start"
                else [opt, v])
        code = identify.main([str(eha), "--out", str(tmp_path / "t.yaml"), *args])
        assert code == 2 and opt in capsys.readouterr().err and not (tmp_path / "t.yaml").exists(), (opt, v)


def test_samples_answered_in_the_safe_state_are_left_out_and_counted_by_reason(tmp_path):
    """Issue 30: a bag recorded while the guard tripped was fitted on what was left of it without a word.
    The samples from the latch on are not fitted (their command is not what the plant got) and the
    report counts them with their reason (the sample number folded, so one latch is one reason)."""
    from ehs_tools import identify
    bag = _bag(tmp_path / "tripped", n=3000, safe_from=2000)
    excluded = {}
    recs = identify.records_from_bag(str(bag), 0.5, 400, "eha", excluded)
    x = excluded[str(bag)]
    assert [r.n for r in recs] == [1500]                                  # 0.5 s .. sample 1999
    assert x["safe_state"] == 1000 and x["usable"] == 1500 and x["invalid_or_missing"] == 0, x
    assert x["safe_reasons"] == {"latched: sample N: angle out of range": 1000}, x
    with pytest.raises(identify.IdentifyError, match="1000 were answered in the safe state"):
        identify.records_from_bag(str(bag), 1.9, 400, "eha", {})         # nothing long enough is left


def test_the_verdict_is_the_core_parameters_and_a_not_identified_set_is_refused_unless_accepted(tmp_path,
                                                                                               monkeypatch):
    """A set is IDENTIFIED only when every core parameter the fit estimated is; one headed NOT IDENTIFIED
    is refused by param_set (plant and model sections alike) unless the section says
    accept_unidentified: true."""
    from conftest import load_doc, write_doc
    from ehs_core.files import find_config, load_yaml
    from ehs_runtime.scenario import load_scenario
    from ehs_tools.identify import CORE, verdict
    ok = {"identified": True, "why_not": ""}
    judged = {k: dict(ok) for k in CORE["eha"] + ("tau1", "tau2")}
    assert verdict("eha", judged) == ("IDENTIFIED", {})
    judged["tau1"] = {"identified": False, "why_not": "95 % interval +-40 %"}      # not a core parameter
    assert verdict("eha", judged)[0] == "IDENTIFIED"
    judged["J"] = {"identified": False, "why_not": "the fit stopped on its budget"}
    assert verdict("eha", judged) == ("NOT IDENTIFIED", {"J": "the fit stopped on its budget"})

    cfg = tmp_path / "config"
    (cfg / "plants").mkdir(parents=True)
    doc = load_yaml(find_config("plants/eha_bench_derived.yaml"))
    doc["identified"] = {"verdict": "NOT IDENTIFIED", "core_not_identified": {"J": "the fit stopped on its budget"}}
    (cfg / "plants" / "eha_unsure.yaml").write_text(yaml.safe_dump(doc))
    monkeypatch.setenv("EHS_CONFIG_DIR", str(cfg))
    scn = load_doc("ch6a_esmobc.yaml")
    for section in ("plant", "model"):
        d = json.loads(json.dumps(scn))
        where = d["ehs_plant"]["ros__parameters"]["plant"] if section == "plant" else d["/**"]["ros__parameters"]["model"]
        where["param_set"] = "eha_unsure"
        with pytest.raises(ConfigError, match="NOT IDENTIFIED .*J: the fit stopped on its budget.*accept_unidentified"):
            load_scenario(str(write_doc(d, tmp_path / f"refused_{section}.yaml")))
        where["accept_unidentified"] = True
        load_scenario(str(write_doc(d, tmp_path / f"accepted_{section}.yaml")))
        where["accept_unidentified"] = "yes"
        with pytest.raises(ConfigError, match="accept_unidentified"):
            load_scenario(str(write_doc(d, tmp_path / f"bad_{section}.yaml")))


def test_each_output_error_stage_shows_its_progress_against_its_budget(tmp_path):
    """Issue 30: 12.5 minutes with no progress shown between the stage lines.  Each stage logs a bar of
    its evaluations against the budget, the cost, the time so far and the most it can still take (at
    least its first and its last evaluation, else one line per 2 s)."""
    import numpy as np

    from conftest import short_scenario
    from ehs_core.files import load_param_set
    from ehs_runtime.runners import run
    from ehs_runtime.scenario import load_scenario
    from ehs_tools import ident
    scn = load_scenario(short_scenario(tmp_path, 2.0, "ident_eha_multisine.yaml"))
    log = run(scn)
    rec = ident.Record("ms", scn.plant.run.dt, np.array(log.u), np.array(log.y), np.array(log.p1), np.array(log.p2))
    lines = []
    ident.identify([rec.piece(500, rec.n)], ident.EHAFixed(load_param_set("eha_bench_derived", "eha")),
                   stages=(10, 20), max_nfev=3, budget=1000, log=lines.append)
    bars = [ln for ln in lines if "evaluation" in ln]
    for stage in ("stage 1/2 (segments of 10)", "stage 2/2 (segments of 20)"):
        mine = [ln for ln in bars if stage in ln]
        assert mine and "evaluation 1/3" in mine[0] and "at most ~" in mine[0], bars
        assert "[####################] evaluation 3/3" in mine[-1], bars
