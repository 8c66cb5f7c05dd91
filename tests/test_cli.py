"""The command line: good runs write complete folders; bad input gives one message."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w

from combviz.cli import main

REPO = Path(__file__).resolve().parents[1]


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "combviz.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def _session(tmp_path, **kw):
    data = {"design": "liner_tp_demo",
            "run": {"duration_s": 0.04, "ramp_s": 0.01, "steady_window_s": 0.02}}
    data.update(kw)
    p = tmp_path / "short.toml"
    p.write_text(tomli_w.dumps(data))
    return p


def test_run_writes_outputs(tmp_path, capsys):
    out = tmp_path / "out"
    # 0.04 s is not steady: its figures are not valid (exit 4); the outputs are the point here
    assert main(["run", str(_session(tmp_path)), "--out", str(out), "--quiet",
                 "--allow-invalid"]) == 0
    summ = json.loads((out / "summary.json").read_text())
    assert summ["session"] == "short" and summ["settings"]["steps"] == 800
    assert {"finger", "collar", "stop_axial", "seal"} <= set(summ["groups"])
    assert (out / "contacts.csv").exists() and (out / "timeseries.npz").exists()
    assert "finger" in capsys.readouterr().out


@pytest.mark.parametrize("content, expect", [
    ('design = "liner_tp_demo"\n[run]\nduration_s = -1\n', "run.duration_s"),
    ('design = "liner_tp_demo"\n[overrides]\n"bodies.liner.mass_kg" = "-3 kg"\n', "greater than 0"),
    ('design = "liner_tp_demo"\nbogus = 1\n', "unknown key"),
    ('design = "liner_tp_demo"\n[run\n', "not valid TOML"),
    ('design = "no_such_design"\n', "design not found"),
])
def test_bad_input_one_message_no_traceback_no_output(tmp_path, content, expect):
    s = tmp_path / "bad.toml"
    s.write_text(content)
    out = tmp_path / "out"
    r = _cli("run", str(s), "--out", str(out))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("combviz: error:") and expect in lines[0]
    assert "bad.toml" in lines[0] or "liner_tp_demo.toml" in lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [s]


def test_missing_session_file(tmp_path):
    r = _cli("run", str(tmp_path / "nope.toml"))
    assert r.returncode == 2 and "file not found" in r.stderr and "Traceback" not in r.stderr


def test_check_and_designs(capsys):
    assert main(["check", str(REPO / "sessions" / "demo.toml")]) == 0
    assert "OK" in capsys.readouterr().out
    assert main(["designs"]) == 0
    assert "oscillator" in capsys.readouterr().out


def test_bench_json_line():
    r = _cli("bench", "--json", "--steps", "500")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1
    data = json.loads(lines[0])
    # the product's own model by default, with the per-part breakdown of the compiled step
    assert data["design"].endswith("ms9e_baseline.toml")
    assert (data["contacts"], data["bodies"], data["joint_dofs"]) == (70, 5, 4)
    assert data["joint_torques"] >= 2  # the aft mount's slider springs (and its hinge friction)
    keys = ["step_us", "python_step_us", "bare_python_step_us", "realtime_factor"]
    if data["c_api"]:
        keys += ["read_us", "kernel_us", "joints_us", "apply_us", "pybullet_step_us", "parts_sum_us"]
    for k in keys:
        assert data[k] > 0, k
    assert data["targets"]["step_us_max"] == 17.0
