"""A lab's own plug-in: examples/ehs_plugin_example, outside src/, works from a plain
``pip install -e`` of itself, and a broken plug-in is named with what it lacks.

Each test installs into a throw-away venv of its own (this environment's packages visible
through a .pth line), so the project's environment is never changed."""
import json
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "ehs_plugin_example"


@pytest.fixture
def venv(tmp_path):
    """A venv whose python sees this environment's site-packages (numpy, yaml, setuptools) and,
    through PYTHONPATH, the built workspace; ``install(path)`` pip-installs -e into it."""
    v = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(v)], check=True)
    py = v / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "_parent_env.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    def install(path):
        r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
                            "--no-build-isolation", "-e", str(path)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-3000:]

    def run(*args):
        return subprocess.run([str(py), *args], capture_output=True, text=True, timeout=300, cwd=ROOT)
    return install, run


def test_the_example_plugin_is_found_and_runs_from_yaml(venv):
    install, run = venv
    install(EXAMPLE)
    r = run("-c", "from ehs_core.registry import OBSERVERS; print(OBSERVERS.origin('svf'))")
    assert r.returncode == 0, r.stderr
    assert "ehs_plugin_example.svf:StateVariableFilter" in r.stdout and "ehs-plugin-example" in r.stdout
    r = run("-m", "ehs_runtime.batch", "--json", str(EXAMPLE / "scenarios" / "ch4_slow_bc_svf.yaml"))
    assert r.returncode == 0, r.stderr
    row = json.loads(r.stdout)["runs"][0]
    assert row["scenario"] == "ch4_slow_bc_svf" and row["samples"] == 20001
    assert 0.0 < row["M_e_deg"] < 30.0          # it tracks (without a disturbance observer, not well)


def test_without_the_plugin_the_name_is_unknown_with_the_valid_ones(venv):
    _install, run = venv
    r = run("-m", "ehs_runtime.batch", str(EXAMPLE / "scenarios" / "ch4_slow_bc_svf.yaml"))
    assert r.returncode == 2
    assert "unknown observer 'svf'" in r.stderr and "desmo" in r.stderr


def test_a_plugin_that_lacks_a_member_is_named_with_what_it_lacks(venv, tmp_path):
    install, run = venv
    pkg = tmp_path / "broken"
    (pkg / "broken_obs").mkdir(parents=True)
    (pkg / "broken_obs" / "__init__.py").write_text(textwrap.dedent('''
        from dataclasses import dataclass
        from ehs_core.params import ParamSet
        class NoStep:                       # no step(), no reset(): not an observer
            name = "nostep"
            @dataclass(frozen=True)
            class Params(ParamSet):
                pass
    '''))
    (pkg / "pyproject.toml").write_text(textwrap.dedent('''
        [build-system]
        requires = ["setuptools>=64"]
        build-backend = "setuptools.build_meta"
        [project]
        name = "broken-obs"
        version = "0.0.1"
        [project.entry-points."ehs.observers"]
        nostep = "broken_obs:NoStep"
        [tool.setuptools]
        packages = ["broken_obs"]
    '''))
    install(pkg)
    r = run("-c", "from ehs_core.registry import OBSERVERS; OBSERVERS.resolve('nostep')")
    assert r.returncode != 0
    assert "observer plug-in 'nostep' from broken_obs:NoStep (package broken-obs)" in r.stderr
    assert "missing" in r.stderr and "step" in r.stderr and "reset" in r.stderr
