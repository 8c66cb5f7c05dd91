"""bench-workflows' result on a tiny run (a 0.2 s oscillator; no can ring, live change or
browser, so it stays fast): the dated JSON it writes with --json FILE has every field the
closing notes and combviz/timings.json read, and no timing is asserted."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_bench_workflows_json_schema_on_a_tiny_run(tmp_path):
    sess = tmp_path / "tiny.toml"
    sess.write_text('name = "tiny"\ndesign = "oscillator"\n\n[run]\nduration_s = 0.2\n'
                    'steady_window_s = 0.1\n', encoding="utf-8")
    out = tmp_path / "bench" / "bench.json"
    env = {**os.environ, "COMBVIZ_CACHE_DIR": str(tmp_path / "cache")}
    r = subprocess.run([sys.executable, "-m", "combviz.cli", "bench-workflows", str(sess),
                        "--repeats", "1", "--no-cans", "--no-live", "--no-browser", "--no-replay",
                        "--json", str(out)], cwd=REPO, env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"wrote {out}" in r.stderr
    res = json.loads(out.read_text())
    assert res["schema"] == 1 and res["session"] == str(sess)
    assert re.fullmatch(r"\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}Z", res["measured"])
    assert res["date"] == res["measured"][:10]
    assert res["cpus"] == os.cpu_count()
    assert len(res["runs_s"]) == 1 and res["run_s"] == res["runs_s"][0] > 0
    assert res["run_cpu_s"] > 0
    # the oscillator has no aft mount: the changed-design run says why it was not timed
    assert "run_changed_s" not in res and "kz_n_per_m" in res["run_changed"]["skipped"]
    for k in ("cans_s", "live_change_s", "browser", "cold_run_s", "replay",
              "replay_first_frame_s"):
        assert k not in res, k  # not asked for: not invented
    for when in ("start", "end"):
        assert len(res["load_average"][when]) == 3
    assert set(res["targets"]) == {"run_s_max", "cans_s_max", "live_change_s_max",
                                   "browser_provisional_s_max", "browser_steady_s_max",
                                   "replay_first_frame_s_max"}
    assert res["meets_targets"] == {"run_s_max": res["run_s"] <= 3.0}
    # stdout: one aligned line per figure (the JSON went to the file)
    assert re.search(r"^\s+run_s: ", r.stdout, re.M)
    # and the stated timings take the run from it
    from combviz import timings

    data = timings.update(res, tmp_path / "timings.json")
    assert data["figures"]["run_warm_s"]["value"] == res["run_s"]
    assert data["figures"]["run_warm_s"]["measured"] == res["date"]
    assert "browser_steady_s" not in data["figures"]
