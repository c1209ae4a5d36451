"""Faults and interruptions lose nothing: diverging physics, kills at any moment,
Ctrl-C and SIGTERM, corrupted checkpoints, and output directories that hold other work.

The runs use a quick variant of the default experiment (shorter settling and script,
8 skeletons) so that a whole run takes a few seconds.
"""

import json
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from skelevo.checkpoint import CHECKPOINT, _sha256
from skelevo.cli import main
from skelevo.config import with_overrides
from skelevo.evaluator import Evaluator

QUICK = """\
task = "crouch"
seed = 2
threads = 1
[physics]
static_time = 1.0
max_time = 4.0
[poses]
script_time = 0.4
[evolution]
population = 8
max_iterations = 12
"""
HUGE_FORCES = {"forces": {"interval": [0.5, 1000.0], "intervals": {f"Spine{k}": [0.5, 1000.0] for k in (1, 2, 3)}}}


def _result(run_dir):
    """Returns result.json without its timings and where it ran (threads, backend): the
    only parts that may differ."""
    record = json.loads((run_dir / "result.json").read_text())
    record.pop("timings")
    record.pop("machine")
    return record


def _default_signals():
    # A shell starts background jobs with SIGINT ignored, and children inherit that;
    # the runs here must get Ctrl-C as a person's terminal gives it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


# The video, film strip and exports at the end of a run are not what these tests check.
AFTER_RUN_OFF = ["--no-render", "--no-export"]


def _skelevo(*args, **kwargs):
    command = [sys.executable, "-m", "skelevo.cli", *map(str, args), *AFTER_RUN_OFF]
    return subprocess.Popen(command, text=True, preexec_fn=_default_signals, **kwargs)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """The quick config and its uninterrupted run: (config path, run directory)."""
    folder = tmp_path_factory.mktemp("quick")
    config = folder / "quick.toml"
    config.write_text(QUICK)
    assert main(["run", "--config", str(config), "--out", str(folder / "reference"), *AFTER_RUN_OFF]) == 0
    return config, folder / "reference"


def _seconds_per_iteration(run_dir):
    """Returns a run's wall time per iteration, s (an upper bound: it includes the start)."""
    record = json.loads((run_dir / "result.json").read_text())
    return record["timings"]["wall_s"] / record["iterations"]


def test_the_quick_run_needs_several_iterations(quick):
    record = _result(quick[1])
    assert record["success"] and record["iterations"] >= 10


def _rows(proc):
    """Yields the iteration number of each table row the run prints."""
    for line in proc.stdout:
        first = line.split()[:1]
        if first and first[0].isdigit():
            yield int(first[0])


def _saved_iteration(run_dir):
    return json.loads((run_dir / CHECKPOINT).read_text())["body"]["iteration"] if (run_dir / CHECKPOINT).exists() else 0


@pytest.mark.slow
def test_a_run_killed_at_random_moments_resumes_to_the_uninterrupted_result(quick, tmp_path):
    config, reference = quick
    out = tmp_path / "killed"
    rng = np.random.default_rng(7)
    saved = []
    for kill in range(5):
        proc = _skelevo("run", "--config", config, "--out", out, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        if kill == 0:  # while it starts: loading, building the scene, writing its first files
            time.sleep(rng.uniform(0.05, 1.0))
        else:  # at a random moment of the iteration after its first new one
            row = next((i for i in _rows(proc) if i > saved[-1]), None)
            assert row is not None, f"the run ended before kill {kill + 1}"
            time.sleep(rng.uniform(0.0, _seconds_per_iteration(reference)))
        assert proc.poll() is None, "the run ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
        saved.append(_saved_iteration(out))
    assert all(b > a for a, b in zip(saved, saved[1:], strict=False)), saved  # each resume went on
    proc = _skelevo("run", "--config", config, "--out", out, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert _result(out) == _result(reference)
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]


def _interrupt_after_iteration(proc, iteration, signum):
    """Sends signum once the run has printed the row of `iteration`; returns (status, stderr)."""
    for line in proc.stdout:
        if line.split()[:1] == [str(iteration)]:
            proc.send_signal(signum)
            break
    _, stderr = proc.communicate(timeout=60)
    return proc.returncode, stderr


PIPES = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE}


@pytest.fixture(scope="module")
def stopped(quick, tmp_path_factory):
    """The quick run stopped with Ctrl-C after its third iteration: (directory, status, stderr)."""
    config, _ = quick
    out = tmp_path_factory.mktemp("stopped") / "run"
    status, stderr = _interrupt_after_iteration(
        _skelevo("run", "--config", config, "--out", out, **PIPES), 3, signal.SIGINT
    )
    return out, status, stderr


@pytest.fixture()
def unfinished(stopped, tmp_path):
    """A copy of the stopped run, to resume or damage."""
    out = tmp_path / "unfinished"
    shutil.copytree(stopped[0], out)
    return out


@pytest.mark.slow
def test_ctrl_c_and_sigterm_exit_130_saying_how_to_resume_and_the_resume_matches(quick, stopped, unfinished):
    _, reference = quick
    out, status, stderr = stopped
    assert status == 130 and stderr.count("\n") == 1, stderr
    assert f"resume with: skelevo run --resume {out}" in stderr and _saved_iteration(out) >= 3
    assert not (out / "result.json").exists()
    status, stderr = _interrupt_after_iteration(_skelevo("run", "--resume", unfinished, **PIPES), 5, signal.SIGTERM)
    assert status == 130 and f"resume with: skelevo run --resume {unfinished}" in stderr, stderr
    assert _saved_iteration(unfinished) >= 5
    # The last part runs at two threads: the result depends neither on threads nor on resuming.
    assert main(["run", "--resume", str(unfinished), "--threads", "2", *AFTER_RUN_OFF]) == 0
    resumed, uninterrupted = _result(unfinished), _result(reference)
    assert resumed["config"].pop("threads") == 2 and uninterrupted["config"].pop("threads") == 1
    assert resumed == uninterrupted


@pytest.mark.parametrize(
    "damage, expected",
    [
        (lambda text: text[: len(text) // 2], "truncated or not JSON"),
        (lambda text: text.replace('"genomes": [[', '"genomes": [[9', 1), "checksum mismatch"),
        (lambda text: "", "truncated or not JSON"),
        (lambda text: '{"format": "something else"}', "not a skelevo checkpoint"),
    ],
    ids=["truncated", "garbled", "empty", "foreign"],
)
def test_a_damaged_checkpoint_is_one_clear_line_and_no_resume(unfinished, damage, expected, capfd):
    path = unfinished / CHECKPOINT
    path.write_text(damage(path.read_text()))
    before = sorted(p.name for p in unfinished.iterdir())
    status = main(["run", "--resume", str(unfinished), *AFTER_RUN_OFF])
    err = capfd.readouterr().err
    assert status == 2 and err.count("\n") == 1 and str(path) in err and expected in err, err
    assert sorted(p.name for p in unfinished.iterdir()) == before  # no result.json, nothing else


def test_a_checkpoint_whose_history_the_optimizer_would_not_ask_is_refused(unfinished, capfd):
    path = unfinished / CHECKPOINT
    document = json.loads(path.read_text())
    document["body"]["steps"][1]["genomes"][0][0] += 1e-9  # consistent checksum, impossible history
    document["sha256"] = _sha256(document["body"])
    path.write_text(json.dumps(document))
    assert main(["run", "--resume", str(unfinished), *AFTER_RUN_OFF]) == 2
    err = capfd.readouterr().err
    assert "iteration 2 of the checkpoint is not what this optimizer asks" in err, err
    assert not (unfinished / "result.json").exists()


def test_run_out_resumes_a_run_of_the_same_config_and_refuses_another(quick, unfinished, capfd):
    config, reference = quick
    other = unfinished.parent / "other.toml"
    other.write_text(QUICK.replace("seed = 2", "seed = 5"))
    assert main(["run", "--config", str(other), "--out", str(unfinished), *AFTER_RUN_OFF]) == 2
    assert "holds a run of another config (seed differs)" in capfd.readouterr().err
    saved = _saved_iteration(unfinished)
    assert main(["run", "--config", str(config), "--out", str(unfinished), *AFTER_RUN_OFF]) == 0
    assert f"resuming after iteration {saved}" in capfd.readouterr().out
    assert _result(unfinished) == _result(reference)


def test_force_starts_afresh_in_a_directory_of_another_run(quick, unfinished, capfd):
    other = unfinished.parent / "other.toml"
    other.write_text(QUICK.replace("max_iterations = 12", "max_iterations = 1"))
    assert main(["run", "--config", str(other), "--out", str(unfinished), "--force", *AFTER_RUN_OFF]) == 1
    assert "resuming" not in capfd.readouterr().out
    assert _result(unfinished)["iterations"] == 1


def test_resume_refuses_options_that_would_change_the_run(unfinished, capfd):
    assert main(["run", "--resume", str(unfinished), "--seed", "9", *AFTER_RUN_OFF]) == 2
    assert "drop --seed" in capfd.readouterr().err


def test_a_run_that_ran_out_of_iterations_goes_on_with_more_as_one_run_with_that_limit(quick, tmp_path, capfd):
    config, reference = quick  # it needs 10 or more iterations
    short = tmp_path / "short.toml"
    short.write_text(QUICK.replace("max_iterations = 12", "max_iterations = 5"))
    out = tmp_path / "short"
    assert main(["run", "--config", str(short), "--out", str(out), *AFTER_RUN_OFF]) == 1
    assert f"to go on with more iterations: skelevo run --resume {out} --max-iterations 25" in capfd.readouterr().out
    assert main(["run", "--resume", str(out), "--max-iterations", "5", *AFTER_RUN_OFF]) == 2
    assert "--max-iterations 5: the run's limit is already 5 iterations" in capfd.readouterr().err
    assert _result(out)["iterations"] == 5  # a refusal changes nothing
    assert main(["run", "--resume", str(out), "--max-iterations", "12", *AFTER_RUN_OFF]) == 0
    assert _result(out) == _result(reference)  # the same iterations, genomes and fitness as one run to 12
    assert main(["run", "--resume", str(out), "--max-iterations", "20", *AFTER_RUN_OFF]) == 2
    assert "the run succeeded; more iterations would not change it" in capfd.readouterr().err


def test_a_diverging_simulation_costs_only_its_own_skeleton(config):
    huge = with_overrides(config, HUGE_FORCES, "test")
    with Evaluator(huge, threads=2) as evaluator:
        plan = evaluator.plan
        modest = np.clip(np.full(plan.size, 2.0), plan.alpha, plan.beta)
        batch = np.vstack([modest, plan.beta, modest])
        together = evaluator(batch)
        alone = evaluator(modest[None, :])
    assert together.diverged.tolist() == [False, True, False]
    assert together.psi[1] == np.inf and together.reason(1) == "diverged"
    assert together.psi[0] == together.psi[2] == alone.psi[0] and np.isfinite(alone.psi[0])


def test_a_run_with_huge_forces_finishes_and_reports_its_diverged_skeletons(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    huge = tmp_path / "huge.toml"
    huge.write_text(
        QUICK.replace("max_iterations = 12", "max_iterations = 3")
        + "[forces]\ninterval = [0.5, 1000.0]\n[forces.intervals]\n"
        + "".join(f"Spine{k} = [0.5, 1000.0]\n" for k in (1, 2, 3))
    )
    out = tmp_path / "huge"
    assert main(["run", "--config", str(huge), "--out", str(out), *AFTER_RUN_OFF]) == 1
    table = capsys.readouterr().out
    record = _result(out)
    assert record["iterations"] == 3 and record["diverged_evaluations"] == record["evaluations"] > 0
    assert sum(row["diverged"] for row in record["history"]) == record["diverged_evaluations"]
    for skeleton in record["history"][-1]["skeletons"]:
        assert skeleton["outcome"] == "diverged" and skeleton["fitness"] is None  # infinite
    assert "diverged" in table.splitlines()[1] and f"{record['diverged_evaluations']} diverged" in table
    assert sorted(p.name for p in tmp_path.iterdir()) == ["huge", "huge.toml"]  # MuJoCo wrote no log file
