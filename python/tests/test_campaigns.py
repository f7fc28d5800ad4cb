"""run, compare and stress from Python: summaries as dicts, trajectories
as arrays, the GIL released, shards that merge into the campaign."""

import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import tandem


def test_run_returns_the_summary_and_the_trajectory(problems, tmp_path):
    result = tandem.run(problems / "g0_blackboard.toml")
    s = result["summary"]
    assert s["scenario"] == "G0" or s["scenario"]
    assert s["steps"] == len(result["trajectory"]["t"])
    assert s["error"] is None and not result["failed"]
    tr = result["trajectory"]
    n = s["steps"]
    assert tr["q"].shape == (n, 5) and tr["u"].shape == (n, 4) and tr["xi"].shape == (n, 2)
    assert tr["status"].dtype.kind == "U" and tr["stuck"].dtype == np.bool_
    assert tr["solver_iterations"].dtype == np.int64 and tr["certificate"].shape == (n, 5)
    assert result["columns"]["q"] == ["x", "y", "theta", "q1", "q2"]
    # The README's G0 result.
    assert np.allclose(s["final_q"], [2.268, 0.148, 0.108, 0.344, 0.517], atol=1e-3)
    # With an output folder, the files of `tandem run` and the same numbers.
    out = tmp_path / "g0"
    written = tandem.run(problems / "g0_blackboard.toml", out)
    assert {p.name for p in out.iterdir()} == {
        "trajectory.csv",
        "summary.json",
        "topview.svg",
        "timeplots.svg",
        "replay.html",
    }
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["final_q"] == written["summary"]["final_q"] == s["final_q"]
    assert np.array_equal(written["trajectory"]["q"], tr["q"])
    with pytest.raises(tandem.Error, match="not empty"):
        tandem.run(problems / "g0_blackboard.toml", out)
    tandem.run(problems / "g0_blackboard.toml", out, force=True, trajectory=False)
    assert tandem.run("blackboard", trajectory=False)["trajectory"] is None


def test_run_equals_the_command_line_tool(problems, tandem_bin, tmp_path):
    import subprocess

    subprocess.run([tandem_bin, "run", str(problems / "qp_q2_obstacle.toml"), "--out", str(tmp_path), "--quiet"], check=True, capture_output=True)
    cli = json.loads((tmp_path / "summary.json").read_text())
    mine = tandem.run(problems / "qp_q2_obstacle.toml")["summary"]
    for key in ["steps", "final_q", "tracking_error_max", "min_obstacle_distance", "status_counts", "certificate_worst"]:
        assert mine[key] == cli[key], key


def test_a_failed_run_is_a_result(problems):
    # A reference that runs away at 900 m/s: the task error passes
    # 10 × max(‖e(0)‖, 1) and the run fails as diverging.
    text = (problems / "g0_blackboard.toml").read_text()
    text = text.replace("end = [3.2, 0.8, 0.0]", "end = [900.0, 0.8, 0.0]").replace('"quintic"', '"linear"')
    text = text.replace("duration = 20.0", "duration = 1.0", 1)
    result = tandem.run(tandem.Scenario.from_toml(text, base_dir=problems))
    assert result["failed"] and "diverging" in result["summary"]["error"]
    assert result["summary"]["error_step"] == len(result["trajectory"]["t"]) - 1


def test_compare_pinv_and_qp(problems, tmp_path):
    c = tandem.compare(problems / "qp_q2_obstacle.toml")
    assert set(c["runs"]) == {"pinv", "qp"} and c["table"] is None
    qp, pinv = c["runs"]["qp"], c["runs"]["pinv"]
    assert qp["summary"]["controller"] == "qp" and pinv["summary"]["controller"] == "pinv"
    assert qp["violations"]["distance_steps"] == 0
    assert qp["summary"]["min_obstacle_distance"] >= 0.1 - 1e-3
    out = tmp_path / "cmp"
    c2 = tandem.compare(problems / "qp_q2_obstacle.toml", out)
    assert "| qp_q2_obstacle | pinv | qp |" in c2["table"]
    assert (out / "comparison.json").exists()
    for side in ["pinv", "qp"]:
        assert np.array_equal(c2["runs"][side]["trajectory"]["u"], c["runs"][side]["trajectory"]["u"])
        assert c2["runs"][side]["violations"] == c["runs"][side]["violations"]
    many = tandem.compare([problems / "s1_whiteboard_qp.toml", problems / "s1_whiteboard_coordinated.toml"], trajectory=False)
    assert set(many["runs"]) == {"s1_whiteboard_qp", "s1_whiteboard_coordinated"}
    with pytest.raises(tandem.ValidationError, match="differ"):
        tandem.compare([problems / "qp_q2_obstacle.toml", problems / "g0_blackboard.toml"])


def test_stress_shards_merge_into_the_campaign():
    whole = tandem.stress("pmm2r", runs=6, seed=3, jobs=1)
    shards = [tandem.stress("pmm2r", runs=6, seed=3, shard=(k, 3), jobs=1) for k in range(3)]
    merged = tandem.merge_stress(shards)
    for key in ["runs", "cycles", "evaluations", "status_counts", "violations", "runs_by_law", "cycles_by_law"]:
        assert merged[key] == whole[key], key
    assert merged["clean"] == whole["clean"]
    assert sorted(merged["shards"]) == ["0/3", "1/3", "2/3"]
    with pytest.raises(tandem.ValidationError, match="twice"):
        tandem.merge_stress([shards[0], shards[0]])
    assert "runs" in whole["table"]


def test_two_threads_give_the_results_of_one_after_the_other(problems):
    paths = [problems / "qp_q2_obstacle.toml", problems / "s2_omni_circle_qp.toml"]
    sequential = [tandem.run(p)["trajectory"] for p in paths]
    with ThreadPoolExecutor(max_workers=2) as pool:
        parallel = [f["trajectory"] for f in pool.map(tandem.run, paths)]
    for a, b in zip(sequential, parallel):
        for key in ["q", "u", "error_norm", "min_distance"]:
            assert np.array_equal(a[key], b[key], equal_nan=True), key
        assert np.array_equal(a["status"], b["status"])
    # Two stress shards in threads equal the same shards one after the other.
    one = [tandem.stress("pmm2r", runs=4, seed=5, shard=(k, 2), jobs=1) for k in range(2)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        two = list(pool.map(lambda k: tandem.stress("pmm2r", runs=4, seed=5, shard=(k, 2), jobs=1), range(2)))
    for a, b in zip(one, two):
        assert a["status_counts"] == b["status_counts"] and a["cycles"] == b["cycles"]


def test_run_releases_the_gil(problems):
    # While a run is in progress in another thread, this thread keeps
    # running Python code: the call does not hold the GIL.
    scenario = tandem.Scenario(problems / "s1_whiteboard_coordinated.toml")
    done = threading.Event()
    ticks = 0

    def work():
        tandem.run(scenario, trajectory=False)
        done.set()

    t = threading.Thread(target=work)
    t.start()
    time.sleep(0.01)
    while not done.is_set():
        ticks += 1
        time.sleep(0)
    t.join()
    assert ticks > 100, ticks
