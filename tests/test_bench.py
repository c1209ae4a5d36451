"""The benchmark suites on tiny settings: their records are complete and consistent with
the runs and evaluations they summarise. No timing is asserted."""

import json

import pytest

from skelevo import bench
from skelevo.cli import main


def _plain_run(tmp_path, seed: int) -> dict:
    """Returns result.json of `skelevo run` of the crouch with this seed, one thread, nothing after the run."""
    run_dir = tmp_path / "plain"
    argv = ["run", "--task", "crouch", "--seed", str(seed), "--threads", "1", "--no-render", "--no-export"]
    main([*argv, "--out", str(run_dir)])
    return json.loads((run_dir / "result.json").read_text())


def _bench(tmp_path, capsys, *argv):
    out = tmp_path / "bench.json"
    status = main(["bench", *argv, "--threads", "2", "--out", str(out)])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    record = json.loads(out.read_text())
    return record, captured.out, out.with_suffix(".md").read_text()


def test_reproduce_summarises_runs_that_agree_with_plain_runs_of_the_same_seeds(tmp_path, capsys):
    record, table, markdown = _bench(tmp_path, capsys, "reproduce", "--task", "crouch", "--seeds", "0:2")
    res = record["results"]
    assert [r["seed"] for r in res["per_run"]] == [0, 1]
    assert res["runs"] == 2 and res["successes"] == sum(r["success"] for r in res["per_run"])
    iterations = sorted(r["iterations"] for r in res["per_run"] if r["success"])
    assert res["iterations_to_success"]["min"] == iterations[0]
    assert res["iterations_to_success"]["max"] == iterations[-1]
    assert "paper" in markdown and markdown == table == record["markdown"]
    assert record["machine"]["cores"] >= 1 and record["commit"]
    assert record["command"].startswith("skelevo bench reproduce --task crouch --seeds 0:2")

    plain = _plain_run(tmp_path, seed=1)
    assert (plain["iterations"], plain["evaluations"]) == (
        res["per_run"][1]["iterations"],
        res["per_run"][1]["evaluations"],
    )


def test_an_out_file_named_as_the_table_keeps_the_record_beside_it_not_over_it(tmp_path, capsys):
    table = tmp_path / "difficulty.md"
    assert main(["bench", "difficulty", "--samples", "2", "--threads", "1", "--out", str(table)]) == 0
    record = json.loads(table.with_suffix(".json").read_text())
    assert table.read_text() == record["markdown"] and record["results"]["random_samples"] == 2
    assert f"wrote {table.with_suffix('.json')} and {table}" in capsys.readouterr().err


def test_difficulty_counts_the_zero_vector_apart_from_the_random_ones(tmp_path, capsys):
    record, _, _ = _bench(tmp_path, capsys, "difficulty", "--samples", "20")
    res = record["results"]
    assert res["zero_stands"] is False  # no force, no rise
    assert res["random_samples"] == 20 and 0 <= res["random_standing"] <= 20
    lo, hi = res["random_standing_rate_95ci"]
    assert lo <= res["random_standing_rate"] <= hi


def test_throughput_times_skelevo_and_raw_rollout_over_the_same_steps(config):
    res = bench.throughput(config, threads=2, population=2, repetitions=1)
    assert abs(res["raw_steps"] - res["skelevo_steps"]) <= res["population"]  # rounding of the mean
    assert len(res["skelevo_s"]) == len(res["raw_s"]) == 1
    assert res["ratio"] == pytest.approx(res["skelevo_steps_per_s"] / res["raw_steps_per_s"])


def test_scaling_measures_one_thread_and_every_core(tmp_path, capsys):
    record, _, _ = _bench(tmp_path, capsys, "scaling", "--population", "2", "--repetitions", "1")
    threads = [r["threads"] for r in record["results"]["by_threads"]]
    assert threads[0] == 1 and threads[-1] >= 2


def test_seed_ranges_that_are_empty_or_malformed_are_one_line_errors(tmp_path, capsys):
    for bad in ("5:5", "x:3", "7", "-1:4"):
        status = main(["bench", "reproduce", f"--seeds={bad}", "--out", str(tmp_path / "b.json")])
        err = capsys.readouterr().err
        assert status == 2 and err.count("\n") == 1 and "A:B" in err
    assert not (tmp_path / "b.json").exists()


def test_run_times_the_command_with_its_cpu_time_and_the_load_beside_each_repetition():
    res = bench.run_command(2, ["--max-iterations", "1", "--threads", "1", "--no-render", "--no-export"])
    assert res["exit_status"] in ([0, 0], [1, 1])  # 1: not every skeleton stands after one iteration
    assert len(res["wall_s"]) == len(res["cpu_s"]) == len(res["load_1min_before_after"]) == 2
    assert all(cpu > 0 for cpu in res["cpu_s"])  # the child's time is counted, not the parent's
    assert all(len(pair) == 2 for pair in res["load_1min_before_after"])
    assert "CPU time" in bench.run_markdown(res) and "load average" in bench.run_markdown(res)


def test_realism_measures_the_best_motion_of_each_run_as_the_run_records_it(tmp_path, capsys):
    record, table, markdown = _bench(tmp_path, capsys, "realism", "--task", "crouch", "--seeds", "0:1")
    res = record["results"]
    [one] = res["per_run"]
    plain = _plain_run(tmp_path, seed=0)
    assert one["realism"] == plain["best"]["realism"]
    assert res["summary"]["rise_duration_s"]["median"] == one["realism"]["rise_duration_s"]
    assert "people" in markdown and markdown == table == record["markdown"]


def test_bodies_runs_the_task_on_every_body_of_the_sweep_across_sex_stature_and_mass(tmp_path, capsys):
    quick = tmp_path / "quick.toml"
    quick.write_text('task = "crouch"\n[evolution]\npopulation = 4\nmax_iterations = 2\n')
    record, table, markdown = _bench(tmp_path, capsys, "bodies", "--config", str(quick), "--seeds", "0:1")
    rows = record["results"]["bodies"]
    assert [r["skeleton"] for r in rows[:2]] == ["adult-male", "adult-male-neck"]
    generated = bench.SWEEP_GENERATED
    assert len(rows) == 2 + len(generated) >= 8
    assert {sex for sex, _, _ in generated} == {"female", "male"}
    assert min(s for _, s, _ in generated) == 1.50 and max(s for _, s, _ in generated) == 2.00
    assert min(m for _, _, m in generated) == 45.0 and max(m for _, _, m in generated) == 120.0
    for row in rows:
        assert row["runs"] == 1 and row["successes"] + len(row["failed_seeds"]) == 1
        assert all(it["max"] <= 2 for it in row["stage_iterations"].values())
        [seed] = row["seeds"]  # each seed's figures, so that sweeps over other seeds combine
        assert seed["seed"] == 0 and seed["success"] == (row["successes"] == 1)
        assert seed["stage_iterations"]["rise"] <= 2
        assert row["skeleton"] in markdown
    assert markdown == table and "Task `crouch`" in markdown
