import json
import subprocess
import sys
import tomllib

from skelevo.cli import main
from skelevo.config import Config, load_config
from skelevo.impulses import make_plan
from skelevo.results import wilson_interval
from skelevo.skeleton import load_skeleton


def _error_of(capsys, argv):
    """Runs the CLI, returns (exit status, stderr) and checks stdout is empty of tracebacks."""
    status = main(argv)
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err + captured.out
    return status, captured.err


def test_bad_command_line_values_exit_two(capsys):
    status, err = _error_of(capsys, ["run", "--seed", "-3"])
    assert status == 2 and err.count("\n") == 1


def test_a_run_refuses_a_non_empty_directory(tmp_path, capsys):
    (tmp_path / "keep.txt").write_text("precious")
    status, err = _error_of(capsys, ["run", "--out", str(tmp_path)])
    assert status == 2 and "not empty" in err
    assert (tmp_path / "keep.txt").read_text() == "precious"


def test_the_printed_default_config_loads_back_to_the_default(capsys, tmp_path):
    assert main(["config"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "default.toml"
    path.write_text(text)
    assert load_config(path) == load_config()
    assert Config.model_validate(tomllib.loads(load_config().to_toml())) == load_config()


def test_a_partial_config_keeps_the_other_defaults(tmp_path):
    path = tmp_path / "partial.toml"
    path.write_text("seed = 7\n[evolution]\nsigma = 0.2\n")
    config, default = load_config(path), load_config()
    assert config.seed == 7 and config.evolution.sigma == 0.2
    assert config.forces == default.forces and config.poses == default.poses


def test_evaluate_writes_each_vector_forces_fitness_and_whether_it_stands(tmp_path, capsys):
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--random", "3", "--seed", "1", "--out", str(out), "--threads", "2"]) == 0
    report = json.loads(out.read_text())
    assert len(report["samples"]) == 4 and report["samples"][0]["kind"] == "zero"
    assert report["summary"]["zero_stands"] is False
    for sample in report["samples"]:
        assert {"forces_Ns", "fitness", "standing", "peak_com_height_m"} <= set(sample)


def test_wilson_interval_brackets_the_proportion():
    lo, hi = wilson_interval(10, 1000)
    assert lo < 0.01 < hi and 0.004 < lo and hi < 0.02


def test_the_console_script_reports_errors_without_a_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[forces]\nchi = -1\n")
    proc = subprocess.run(
        [sys.executable, "-m", "skelevo.cli", "run", "--config", str(bad)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("skelevo: error:") and "forces.chi" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_evaluate_refuses_an_output_it_cannot_write_before_simulating(tmp_path, capsys):
    status, err = _error_of(capsys, ["evaluate", "--random", "2", "--out", str(tmp_path)])
    assert status == 2 and "is a directory" in err
    status, err = _error_of(capsys, ["evaluate", "--random", "2", "--out", str(tmp_path / "no" / "x.json")])
    assert status == 2 and "does not exist" in err


def test_replay_of_a_directory_that_is_not_a_run_is_a_clear_error(tmp_path, capsys):
    status, err = _error_of(capsys, ["replay", str(tmp_path), "--out", str(tmp_path / "m.npz")])
    assert status == 2 and "no result.json" in err


def test_a_partial_config_may_choose_other_active_bones(tmp_path):
    path = tmp_path / "legs.toml"
    path.write_text("[forces]\nactive_bones = ['L-UpperLeg', 'R-UpperLeg']\n")
    config = load_config(path)
    plan = make_plan(load_skeleton(), config.forces, config.physics.timestep)
    assert plan.bones == (9, 17)


def test_the_shipped_default_file_and_the_typed_defaults_agree():
    crouch = load_config(task="crouch")  # the default file, then the crouch task, which adds only its [start]
    assert (
        crouch.start.posture == "crouch" and crouch.model_copy(update={"start": None, "task": "floor-sit"}) == Config()
    )
    assert load_config().task == Config().task == "floor-sit"  # the default experiment: the paper's seat


def test_a_resumed_run_refuses_choices_that_belong_to_the_stored_run(tmp_path, capsys):
    for extra in (["--skeleton", "adult-female"], ["--task", "chair"], ["--auto-bones"], ["--force"]):
        status, err = _error_of(capsys, ["run", "--resume", str(tmp_path), *extra])
        assert status == 2 and err.count("\n") == 1 and f"drop {extra[0]}" in err


def test_counts_of_zero_and_unknown_skeletons_are_one_line_errors_naming_the_option(tmp_path, capsys):
    out = tmp_path / "bench" / "b.json"
    for argv, option in (
        (["bench", "throughput", "--population", "0", "--out", str(out)], "--population"),
        (["bench", "run", "--repetitions", "0", "--out", str(out)], "--repetitions"),
        (["evaluate", "--random", "0", "--out", str(out)], "--random"),
        (["run", "--skeleton", "nobody", "--out", str(tmp_path / "run")], "--skeleton"),
        (["bench", "difficulty", "--backend", "ray", "--out", str(out)], "--backend ray"),
    ):
        status, err = _error_of(capsys, argv)
        assert status == 2 and err.count("\n") == 1 and option in err, err
    assert list(tmp_path.iterdir()) == []  # nothing written, not even a directory
