"""The Python API: the CLI is a client of it, so both give the same run; the typed record
converts result.json's 1-based indices once; library errors name arguments, not flags."""

import ast
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import skelevo
from skelevo.cli import main
from skelevo.record import RunRecord

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"task": "crouch", "seed": 3, "max_iterations": 2, "threads": 1}  # one stage: quick


def _without_timings(path: Path) -> dict:
    record = json.loads((path / "result.json").read_text())
    record.pop("timings"), record.pop("machine")
    return record


@pytest.fixture(scope="module")
def library_run(tmp_path_factory):
    """Two iterations of the default experiment, seed 3, run through skelevo.run."""
    rows = []
    out = tmp_path_factory.mktemp("api") / "run"
    run = skelevo.run(skelevo.load_config(**SMALL), out=out, render=False, export=False, on_iteration=rows.append)
    return run, rows


def test_the_command_and_the_library_write_the_same_result_for_the_same_seed(library_run, tmp_path):
    run, _ = library_run
    argv = [
        "run",
        "--task",
        "crouch",
        "--seed",
        "3",
        "--max-iterations",
        "2",
        "--threads",
        "1",
        "--no-render",
        "--no-export",
    ]
    assert main([*argv, "--out", str(tmp_path / "cli")]) in (0, 1)
    assert _without_timings(tmp_path / "cli") == _without_timings(run.directory)


def test_on_iteration_sees_each_row_as_the_record_holds_it(library_run):
    run, rows = library_run
    assert [row.iteration for row in rows] == [1, 2]
    for row, stored in zip(rows, run.history, strict=True):
        assert (row.best, row.cloned, row.elite) == (stored.best, stored.cloned, stored.elite)
        assert np.array_equal(row.fitness, stored.fitness)


def test_the_record_numbers_members_from_one_and_indexes_them_from_zero(library_run):
    run, _ = library_run
    raw = json.loads((run.directory / "result.json").read_text())
    record = RunRecord.load(run.directory)
    for row, stored in zip(record.history, raw["history"], strict=True):
        assert row.members[row.best].number == stored["best"]  # the file's 1-based best
        assert [row.members[i].number for i in row.cloned] == stored["cloned"]
        assert [row.members[i].number for i in row.elite] == stored["elite"]
        assert sorted([row.best, *row.cloned, *row.elite]) == list(range(raw["population_size"]))
    assert record.member(raw["best"]["index"]) is record.best  # member() takes the table's numbers
    assert list(record.best.forces) == raw["best"]["forces_Ns"]
    assert record.member(1, iteration=1).number == 1


def test_a_diverged_member_has_infinite_fitness_in_the_record(library_run, tmp_path):
    run, _ = library_run
    copy = shutil.copytree(run.directory, tmp_path / "copy")
    raw = json.loads((copy / "result.json").read_text())
    raw["history"][0]["skeletons"][4]["fitness"] = None  # how result.json writes a diverged one
    (copy / "result.json").write_text(json.dumps(raw))
    row = RunRecord.load(copy).iteration(1)
    assert row.members[4].fitness == np.inf and row.fitness[4] == np.inf


def test_a_member_outside_the_population_names_the_argument_and_the_cli_its_flag(library_run, capsys):
    run, _ = library_run
    with pytest.raises(skelevo.ConfigError) as error:
        skelevo.replay(run.directory, member=11)
    assert error.value.field == "member" and "--" not in str(error.value)
    assert main(["replay", str(run.directory), "--member", "11", "--out", str(run.directory / "m.npz")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--member 11: the run has members 1..10" in err


def test_the_old_skeleton_index_on_export_is_deprecated_and_writes_the_same_files(library_run, tmp_path, capsys):
    run, _ = library_run
    old, new = (shutil.copytree(run.directory, tmp_path / name) for name in ("old", "new"))
    assert main(["export", str(new), "--member", "2"]) == 0
    assert "deprecated" not in capsys.readouterr().err
    assert main(["export", str(old), "--skeleton", "2"]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--skeleton 2 is deprecated" in err and "--member 2" in err
    for name in ("best.bvh", "best.glb"):
        assert (old / name).read_bytes() == (new / name).read_bytes()


def test_no_library_error_names_a_command_line_flag():
    named = []
    for path in sorted((ROOT / "src" / "skelevo").rglob("*.py")):
        if "cli" in path.relative_to(ROOT / "src" / "skelevo").parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                texts = [n.value for n in ast.walk(node.exc) if isinstance(n, ast.Constant)]
                named += [f"{path.name}:{node.lineno}" for text in texts if re.search(r"--[a-z]", str(text))]
    assert named == []


def test_importing_skelevo_loads_neither_mujoco_nor_the_cli():
    code = "import sys, skelevo; print(sorted(m for m in ('mujoco', 'skelevo.cli', 'pydantic') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python API") :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # its run directory goes under runs/ here
    namespace: dict = {}
    exec(compile(_readme_example(), "README.md", "exec"), namespace)
    run = namespace["run"]
    assert run.success and run.directory.is_dir() and not run.directory.is_absolute()
    assert (run.directory / "best.bvh").is_file() and (run.directory / "report.html").is_file()
    assert namespace["motion"].standing and f"True {run.iterations}" in capsys.readouterr().out


def test_overrides_by_key_or_by_section_reach_the_same_config():
    by_key = skelevo.load_config(seed=3, max_iterations=2, sigma=0.2, active_bones=["L-UpperLeg", "R-UpperLeg"])
    mixed = skelevo.load_config(
        seed=3, max_iterations=2, evolution={"sigma": 0.2}, forces={"active_bones": ["L-UpperLeg", "R-UpperLeg"]}
    )
    assert by_key == mixed and by_key.evolution.max_iterations == 2 and by_key.evolution.sigma == 0.2
    with pytest.raises(skelevo.ConfigError) as error:
        skelevo.load_config(sigmaa=0.2)
    assert error.value.field == "sigmaa"


def test_the_motions_the_evolution_keeps_are_those_a_fresh_simulation_of_the_run_gives(library_run):
    from skelevo.evaluator import Evaluator
    from skelevo.motion import RunSimulations

    run, _ = library_run
    record = RunRecord.load(run.directory)
    genomes = {member.forces.tobytes(): member.forces for row in record.history for member in row.members}
    with Evaluator(skelevo.load_config(**SMALL)) as evaluator:
        evaluator.keep_motions()
        for genome in reversed(list(genomes.values())):  # one at a time, in another order than the evolution's
            evaluator(genome[None, :])
    kept = RunSimulations(run.directory, threads=1, kept={None: evaluator.motions}).of()
    fresh = RunSimulations(run.directory, threads=1).of()
    assert len(kept.qpos) == len(fresh.qpos) == len(genomes)
    for j, genome in enumerate(kept.forces):
        assert kept.qpos[j] is evaluator.motions[genome.tobytes()].qpos  # taken, not simulated again
        assert np.array_equal(kept.qpos[j], fresh.qpos[j])  # to the bit: batch and order do not matter
    assert np.array_equal(kept.settled, fresh.settled) and np.array_equal(kept.psi, fresh.psi)
    assert np.array_equal(kept.motion_of, fresh.motion_of)


def test_the_report_shows_how_the_best_moves_as_result_json_measured_it_beside_people(library_run):
    run, _ = library_run
    page = (run.directory / "report.html").read_text()
    measured = run.record.document["best"]["realism"]
    section = page[page.index("<h2>How the best moves</h2>") : page.index("<h2>Fitness</h2>")]
    assert f"<td>{measured['impulse_bw']:.3g} × body weight × 1 s</td>" in section
    assert f"<td>{measured['rise_duration_s']:.3g} s</td>" in section
    assert ", ".join(f"{v:.3g}" for v in measured["foot_slide_m"]) in section
    assert "Bohannon and Lusardi 2004" in section and "0: planted feet" in section
