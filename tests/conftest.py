import pytest

from skelevo.config import load_config
from skelevo.evaluator import Evaluator


@pytest.fixture(scope="session")
def config():
    """The shipped default experiment."""
    return load_config()


@pytest.fixture(scope="session")
def evaluator(config):
    with Evaluator(config, threads=2) as ev:
        yield ev
