import importlib.util
import os

import pytest

from skelevo.config import load_config
from skelevo.evaluator import Evaluator


def require_tool(name: str, available: bool, how: str) -> None:
    """Skips the test when an external tool is missing, with how to get it; fails
    instead where SKELEVO_REQUIRE_TOOLS=1 (CI, whose .ci/run installs every tool)."""
    if available:
        return
    if os.environ.get("SKELEVO_REQUIRE_TOOLS") == "1":
        pytest.fail(f"{name} is missing but SKELEVO_REQUIRE_TOOLS=1: {how}")
    pytest.skip(f"{name} is missing: {how}")


def require_gl() -> None:
    """Skips the test (fails under SKELEVO_REQUIRE_TOOLS=1) unless MuJoCo can render
    offscreen here."""
    from skelevo.render import NoOpenGL, probe_gl

    try:
        probe_gl()
    except NoOpenGL:
        require_tool("OpenGL", False, "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0")


@pytest.fixture(scope="session")
def config():
    """The crouch task: the one-stage experiment (the shipped defaults, no task sections)
    the machinery tests run; the default experiment, floor-sit, has two stages."""
    return load_config(task="crouch")


@pytest.fixture(scope="session")
def evaluator(config):
    with Evaluator(config, threads=2) as ev:
        yield ev


@pytest.fixture(scope="session")
def measuring_evaluator():
    """The crouch task with a polish that weighs foot slide and jitter, so that its
    simulation measures them for every skeleton."""
    import skelevo

    weighed = skelevo.load_config(task="crouch", polish=1, polish_slide_weight=1.0, polish_jitter_weight=1.0)
    with Evaluator(weighed, threads=2) as ev:
        yield ev


@pytest.fixture(scope="session")
def ray_cluster():
    """One private Ray cluster for the whole session: 2 CPUs, loopback only, no dashboard.

    Yields the connected ray module; the cluster stops when the session ends."""
    # find_spec, not import: skelevo imports ray itself, after keeping it on loopback
    require_tool("ray", importlib.util.find_spec("ray") is not None, "pip install -e '.[ray]'")
    from skelevo.backends.ray import connection

    with connection(None, cpus=2) as ray:
        yield ray


@pytest.fixture
def simulated(monkeypatch):
    """The number of genomes of each batch that skelevo.motion simulates (to replay a run's
    motions) from now on: empty while it takes them from what the evolution kept."""
    from skelevo import motion

    batches = []
    evaluate = motion.evaluate

    def counted(simulator, goal, genomes, keep_trajectory=False):
        batches.append(len(genomes))
        return evaluate(simulator, goal, genomes, keep_trajectory=keep_trajectory)

    monkeypatch.setattr(motion, "evaluate", counted)
    return batches
