import importlib.util
import os

import pytest

from skelevo.config import load_config
from skelevo.evaluator import Evaluator


def require_tool(name: str, available: bool) -> None:
    """Skips the calling test when ``name`` is missing; fails it instead under
    SKELEVO_REQUIRE_TOOLS=1 (as .ci/run sets), so that CI never silently skips."""
    if available:
        return
    if os.environ.get("SKELEVO_REQUIRE_TOOLS") == "1":
        pytest.fail(f"{name} is not installed and SKELEVO_REQUIRE_TOOLS=1")
    pytest.skip(f"{name} is not installed")


@pytest.fixture(scope="session")
def config():
    """The shipped default experiment."""
    return load_config()


@pytest.fixture(scope="session")
def evaluator(config):
    with Evaluator(config, threads=2) as ev:
        yield ev


@pytest.fixture(scope="session")
def ray_cluster():
    """One private Ray cluster for the whole session: 2 CPUs, loopback only, no dashboard.

    Yields the connected ray module; the cluster stops when the session ends."""
    require_tool("ray", importlib.util.find_spec("ray") is not None)  # find_spec: importing ray comes later
    from skelevo.backends.ray import connection

    with connection(None, cpus=2) as ray:
        yield ray
