"""Backstepping (4.25)-(4.29) on the thesis plant, continuous and sampled."""
import copy
import math

import pytest

from conftest import load_doc, write_doc
from ehs_runtime.scenario import load_scenario
from ehs_core.metrics import RAD2DEG, tracking_metrics
from ehs_runtime.runners import run


def short(tmp_path, name, T=12.0):
    doc = copy.deepcopy(load_doc(name))
    doc["/**"]["ros__parameters"]["run"].update(duration=T, window_t0=max(T - 4.0, 0.0), window_t1=T)
    return load_scenario(write_doc(doc, tmp_path / name))


@pytest.mark.parametrize("semantics", ["continuous", "sampled"])
def test_ch4_ordering_desmo_deso_seso(tmp_path, semantics):
    M = {}
    for c in ("desmo_bc", "deso_bc", "seso_bc"):
        s = short(tmp_path, f"ch4_slow_{c}.yaml")
        log = run(s, semantics)
        assert all(math.isfinite(v) for v in log.e)
        M[c] = tracking_metrics(log.t, log.e, *s.plant.run.window).scaled(RAD2DEG).M_e
    assert M["desmo_bc"] < M["deso_bc"] < M["seso_bc"], M
    assert M["desmo_bc"] < 0.15                     # thesis Table 4-2: 0.0864 deg
