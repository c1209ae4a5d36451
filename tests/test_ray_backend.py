"""The Ray backend gives the in-process result, survives a killed worker, stays on loopback."""

import ipaddress
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from skelevo.backends import BackendError
from skelevo.cli import main
from skelevo.evolution import evolve
from skelevo.optimizers import make_optimizer


def _result_without_timings(out: Path) -> dict:
    record = json.loads((out / "result.json").read_text())
    for key in ("timings", "machine"):  # wall time, and where it ran
        record.pop(key)
    return record


def test_without_ray_the_ray_backend_says_how_to_install_it_and_writes_nothing(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now fails, as when it is not installed
    status = main(["run", "--task", "crouch", "--backend", "ray", "--out", str(tmp_path / "run")])
    error = capsys.readouterr().err
    assert status == 2 and error.count("\n") == 1
    assert "pip install 'skelevo[ray]'" in error
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("option", [["--workers", "2"], ["--address", "auto"], ["--batch-size", "4"]])
def test_ray_options_without_the_ray_backend_are_refused(option, tmp_path, capsys):
    status = main(["run", "--task", "crouch", *option, "--out", str(tmp_path / "run")])
    assert status == 2 and "needs --backend ray" in capsys.readouterr().err


def _listening_addresses(pids: set[int]) -> list[str]:
    """Returns the local address of every listening TCP socket that one of ``pids`` holds."""
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:  # the process ended meanwhile
            continue
    addresses = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state == "0A" and inode in inodes:  # 0A: LISTEN
                ip_hex = local.split(":")[0]
                # the kernel prints each 32-bit word of the address in host (little-endian) order
                raw = b"".join(bytes.fromhex(ip_hex[i : i + 8])[::-1] for i in range(0, len(ip_hex), 8))
                addresses.append(str(ipaddress.ip_address(raw)))
    return addresses


def _descendants(pid: int) -> set[int]:
    parent_of = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            parent_of[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    tree, grew = {pid}, True
    while grew:
        more = {child for child, parent in parent_of.items() if parent in tree} - tree
        tree |= more
        grew = bool(more)
    return tree


def test_the_private_cluster_listens_on_loopback_only(ray_cluster):
    addresses = _listening_addresses(_descendants(os.getpid()))
    assert len(addresses) >= 3  # at least the GCS, the raylet and this driver
    for address in addresses:
        ip = ipaddress.ip_address(address)
        assert ip.is_loopback or (ip.version == 6 and ip.ipv4_mapped and ip.ipv4_mapped.is_loopback), address


def test_a_run_on_a_cluster_gives_the_in_process_result(ray_cluster, tmp_path):
    """skelevo joins the running cluster by address in its own process, as a person would."""
    address = ray_cluster.get_runtime_context().gcs_address
    common = ["run", "--task", "crouch", "--seed", "3", "--max-iterations", "2", "--threads", "2"]
    ray_out, local_out = tmp_path / "ray", tmp_path / "local"
    command = [sys.executable, "-m", "skelevo.cli", *common, "--out", str(ray_out)]
    command += ["--backend", "ray", "--address", address, "--workers", "2", "--batch-size", "3"]
    ran = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert ran.returncode in (0, 1), ran.stderr
    assert main([*common, "--out", str(local_out)]) == ran.returncode
    assert _result_without_timings(ray_out) == _result_without_timings(local_out)
    machine = json.loads((ray_out / "result.json").read_text())["machine"]
    assert machine["backend"] == "ray" and machine["workers"] == 2


def test_a_worker_killed_mid_iteration_costs_a_retry_not_the_run(ray_cluster, config, evaluator):
    from skelevo.backends.ray import RayEvaluator

    evolution = config.evolution.model_copy(update={"max_iterations": 2})
    expected = evolve(evaluator, make_optimizer(evaluator.plan, evolution, np.random.default_rng(5)))
    with RayEvaluator(config, workers=2, batch_size=2) as cluster:
        pids_before = cluster.worker_pids()
        killed = []

        def evaluate_killing_the_first_worker_once(genomes):
            in_flight = cluster.submit(genomes)  # the first worker now holds a batch
            if not killed:
                os.kill(pids_before[0], signal.SIGKILL)
                killed.append(pids_before[0])
            return cluster.collect(in_flight)

        optimizer = make_optimizer(cluster.plan, evolution, np.random.default_rng(5))
        result = evolve(evaluate_killing_the_first_worker_once, optimizer)
        pids_after = cluster.worker_pids()
    assert killed and pids_after[0] != pids_before[0]  # it died and was restarted
    assert pids_after[1] == pids_before[1]
    assert result.iterations == expected.iterations and result.evaluations == expected.evaluations
    for got, want in zip(result.history, expected.history, strict=True):
        assert np.array_equal(got.forces, want.forces) and np.array_equal(got.fitness, want.fitness)
        assert (got.best, got.cloned) == (want.best, want.cloned)


def _power_in_another_process(x: int, power: int) -> tuple[int, int]:
    return x**power, os.getpid()


def test_map_runs_yields_every_result_in_order_from_ray_tasks(ray_cluster):
    from skelevo.backends.ray import map_runs

    # Workers cannot import a test module (tests/ is not a package): ship its functions by value.
    ray_cluster.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    results = list(map_runs(_power_in_another_process, [(x, 2) for x in range(7)]))
    assert [value for value, _ in results] == [x * x for x in range(7)]
    assert os.getpid() not in {pid for _, pid in results}


def test_independent_runs_on_the_cluster_give_the_in_process_summaries(ray_cluster, config):
    from skelevo import bench
    from skelevo.backends.ray import map_runs

    short = config.model_copy(update={"evolution": config.evolution.model_copy(update={"max_iterations": 2})})
    here = bench.reproduce(short, [0, 1], threads=1)
    there = bench.reproduce(short, [0, 1], threads=1, map_runs=map_runs)
    for summaries in (here, there):
        for run in summaries["per_run"]:
            for timing in ("wall_s", "simulated_skeleton_s_per_wall_s"):
                run.pop(timing)
    assert there["per_run"] == here["per_run"]


def test_an_address_where_no_cluster_listens_is_refused_at_once():
    from skelevo.backends.ray import _check_reachable

    with pytest.raises(BackendError, match="no Ray cluster answers there"):
        _check_reachable("127.0.0.1:1")
    with pytest.raises(BackendError, match="expected auto or HOST:PORT"):
        _check_reachable("nowhere")


def test_a_staged_run_on_the_cluster_gives_the_in_process_result(ray_cluster, tmp_path):
    """Every stage's evaluations on the workers (each built from the stage's chained start)."""
    import skelevo

    config = skelevo.load_config(task="supine", seed=0, threads=1, population=6, max_iterations=4)
    on_ray = skelevo.run(config, out=tmp_path / "ray", backend="ray", workers=2, render=False, export=False)
    local = skelevo.run(config, out=tmp_path / "local", render=False, export=False)
    assert len(on_ray.record.stages) >= 2  # the sit passed: the crouch ran from the sit's end
    assert _result_without_timings(on_ray.directory) == _result_without_timings(local.directory)
    assert json.loads((on_ray.directory / "result.json").read_text())["machine"]["backend"] == "ray"
