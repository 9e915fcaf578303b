"""Studies on a Ray cluster (issue 20): the test starts a cluster of its own on 127.0.0.1 (two worker
slots, its own token and ports), runs a sweep and a tuning study there and here, and stops it again."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import pytest
import yaml

pytest.importorskip("ray", reason="Ray is not installed (scripts/requirements-wheels.lock pins it; ./ehs setup "
                                  "installs it)")

from ehs_tools.workers import LocalRayCluster  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    cl = LocalRayCluster(cpus=2)
    cl.start()
    try:
        yield cl
    finally:
        left = cl.stop()
        assert not left, f"Ray processes still alive after stop: {left}"
        assert not cl.pids()


def _cli(cl, *args, timeout=600):
    r = subprocess.run([sys.executable, "-m", "ehs_tools.cli", *map(str, args)], capture_output=True, text=True,
                       timeout=timeout, env={**os.environ, **cl.env})
    return r.returncode, r.stdout, r.stderr


def _study(tmp_path, tune=None):
    st = {"name": "r", "cases": [{"label": "DESMO-BC", "scenario": "scenarios/ch4_slow_desmo_bc.yaml"},
                                 {"label": "SESO-BC", "scenario": "scenarios/ch4_slow_seso_bc.yaml"}],
          "mode": "monte_carlo", "samples": 4, "seed": 9, "duration": 0.5,
          "vary": {"plant.params.beta_e": {"uniform": [-0.2, 0.2], "relative": True},
                   "plant.params.J": {"uniform": [-0.2, 0.2], "relative": True}}}
    if tune:
        st["cases"] = st["cases"][:1]
        st["tune"] = tune
    f = tmp_path / ("tune.yaml" if tune else "sweep.yaml")
    f.write_text(yaml.safe_dump({"study": st}, sort_keys=False))
    return f


def _listening_on(pids: set) -> set:
    """The local addresses of the TCP sockets the processes ``pids`` listen on (/proc/net/tcp{,6})."""
    inodes = set()
    for p in pids:
        try:
            for fd in os.listdir(f"/proc/{p}/fd"):
                try:
                    link = os.readlink(f"/proc/{p}/fd/{fd}")
                except OSError:
                    continue
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            continue
    out = set()
    for table, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        for line in open(table).read().splitlines()[1:]:
            f = line.split()
            if f[3] != "0A" or f[9] not in inodes:                 # 0A: LISTEN
                continue
            hexaddr = f[1].split(":")[0]
            if v6:
                b = bytes.fromhex(hexaddr)
                words = b"".join(b[i:i + 4][::-1] for i in range(0, 16, 4))
                import ipaddress
                a = ipaddress.IPv6Address(words)
                out.add(str(a.ipv4_mapped) if a.ipv4_mapped else str(a))
            else:
                out.add(".".join(str(int(hexaddr[i:i + 2], 16)) for i in (6, 4, 2, 0)))
    return out


def test_the_cluster_listens_on_the_loopback_only(cluster):
    addrs = _listening_on(set(cluster.pids()))
    assert addrs, "the cluster's processes listen on nothing?"
    assert addrs <= {"127.0.0.1", "::1"}, addrs


def test_a_sweep_on_ray_computes_the_runs_this_process_computes(cluster, tmp_path):
    f = _study(tmp_path)
    code, out, err = _cli(cluster, "sweep", f, "--workers", "1", "--out", tmp_path / "here", "--json")
    assert code == 0, err[-2000:]
    code, out, err = _cli(cluster, "sweep", f, "--ray", cluster.address, "--out", tmp_path / "ray", "--json")
    assert code == 0, err[-2000:]
    assert "Ray cluster at 127.0.0.1" in json.loads(out)["executor"] and "(2 CPUs)" in json.loads(out)["executor"]
    from ehs_tools.sweep import METRICS
    key = ("case", "point", *METRICS, "digest")         # every metric, to the last bit
    here = [tuple(r[k] for k in key) for r in json.loads((tmp_path / "here" / "results.json").read_text())["rows"]]
    ray = [tuple(r[k] for k in key) for r in json.loads((tmp_path / "ray" / "results.json").read_text())["rows"]]
    assert len(here) == 8 and here == ray
    assert len({r[-1] for r in here}) == 8              # eight different runs, not one run eight times


def test_a_tuning_study_on_ray_is_the_one_run_here(cluster, tmp_path):
    f = _study(tmp_path, tune={"trials": 4, "seed": 1, "startup": 2, "prune_every": 2,
                               "params": {"controller.params.k1": {"low": 100.0, "high": 1000.0, "log": True}},
                               "objectives": [{"metric": "M_e", "over": "max"}]})
    code, _out, err = _cli(cluster, "tune", f, "--workers", "1", "--out", tmp_path / "here")
    assert code == 0, err[-2000:]
    code, out, err = _cli(cluster, "tune", f, "--ray", cluster.address, "--out", tmp_path / "ray")
    assert code == 0, err[-2000:]
    assert "Ray cluster at 127.0.0.1" in out

    def rows(d):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in csv.DictReader(open(d / "trials.csv"))]
    assert rows(tmp_path / "here") == rows(tmp_path / "ray") and len(rows(tmp_path / "here")) == 4


def test_a_wrong_address_is_a_clear_error(cluster, tmp_path):
    from ehs_tools.workers import _free_port
    code, _out, err = _cli(cluster, "sweep", _study(tmp_path), "--ray", f"127.0.0.1:{_free_port()}",
                           "--out", tmp_path / "x", timeout=300)
    assert code == 2 and "no Ray cluster there" in err, err[-2000:]
