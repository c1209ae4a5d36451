"""Every config error a person can make is one line naming the file, the key (and its
line), what was expected and what was found; exit status 2; nothing written.

The corpus is ``tests/bad_configs/*.toml``; each file says in its first two lines which
key the message must name and a fragment it must contain.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skelevo.cli import main
from skelevo.config import Config, load_config
from skelevo.errors import ConfigError

CORPUS = sorted((Path(__file__).parent / "bad_configs").glob("*.toml"))


def _header(path: Path) -> tuple[str, str]:
    key_line, expect_line = path.read_text().splitlines()[:2]
    return key_line.removeprefix("# key: "), expect_line.removeprefix("# expect: ")


def _run_cli(capfd, monkeypatch, tmp_path, argv):
    """Runs `skelevo` in an empty working directory; returns (status, stderr, stdout)."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    status = main(argv)
    out, err = capfd.readouterr()
    assert list(work.iterdir()) == [], "nothing may be written, not even a log"
    return status, err, out


def test_the_corpus_covers_at_least_25_mistakes():
    assert len(CORPUS) >= 25


@pytest.mark.parametrize("path", CORPUS, ids=[p.stem for p in CORPUS])
def test_a_bad_config_is_one_line_naming_file_and_key_exit_two_nothing_written(path, tmp_path, capfd, monkeypatch):
    key, expected = _header(path)
    out = tmp_path / "run"
    status, err, stdout = _run_cli(capfd, monkeypatch, tmp_path, ["run", "--config", str(path), "--out", str(out)])
    assert status == 2
    assert err.count("\n") == 1 and err.startswith(f"skelevo: error: {path}: "), err
    assert key in err and expected in err, err
    assert "Traceback" not in err + stdout
    assert not out.exists()
    line = re.search(r"\(line (\d+)", err)
    if line and not key.startswith("line"):  # the line it names is the one that sets the key
        assert key.split(".")[-1] in path.read_text().splitlines()[int(line.group(1)) - 1]


def test_the_console_script_reports_a_corpus_error_in_one_line():
    path = CORPUS[0]
    proc = subprocess.run(
        [sys.executable, "-m", "skelevo.cli", "run", "--config", str(path)], capture_output=True, text=True
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and _header(path)[0] in proc.stderr


@pytest.mark.parametrize(
    "make, expected",
    [
        (lambda d: d / "missing.toml", "config file does not exist"),
        (lambda d: d, "cannot read config file"),  # a directory
        (lambda d: (d / "latin1.toml").write_bytes(b"# caf\xe9\n") and d / "latin1.toml", "cannot read config file"),
    ],
    ids=["missing", "a-directory", "not-utf8"],
)
def test_a_config_file_that_cannot_be_read_is_one_line(make, expected, tmp_path, capfd, monkeypatch):
    folder = tmp_path / "configs"
    folder.mkdir()
    path = make(folder)
    status, err, _ = _run_cli(capfd, monkeypatch, tmp_path, ["run", "--config", str(path)])
    assert status == 2 and err.count("\n") == 1 and str(path) in err and expected in err, err


@pytest.mark.skipif(os.geteuid() == 0, reason="root may read any file")
def test_an_unreadable_config_file_is_one_line(tmp_path, capfd, monkeypatch):
    path = tmp_path / "secret.toml"
    path.write_text("seed = 1\n")
    path.chmod(0)
    status, err, _ = _run_cli(capfd, monkeypatch, tmp_path, ["run", "--config", str(path)])
    assert status == 2 and err.count("\n") == 1 and "cannot read config file" in err


def test_an_output_directory_that_cannot_be_written_is_one_line(tmp_path, capfd, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    out = blocker / "run"
    status, err, _ = _run_cli(capfd, monkeypatch, tmp_path, ["run", "--out", str(out), "--max-iterations", "1"])
    assert status == 2 and err.count("\n") == 1 and f"--out {out}: cannot write there" in err, err
    assert blocker.read_text() == "not a directory"


# Random TOML documents: keys the loader knows, near misses and nonsense, at any depth,
# holding any TOML value; and raw text that may not be TOML at all.
KNOWN = sorted({*Config.model_fields, "physics", "timestep", "population", "interval", "x", "active_bones", "chii"})
scalars = st.one_of(
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
)
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=3), max_leaves=6)
documents = st.recursive(
    st.dictionaries(st.sampled_from(KNOWN) | st.text(min_size=1, max_size=5), values, max_size=3),
    lambda inner: st.dictionaries(st.sampled_from(KNOWN), inner | values, max_size=3),
    max_leaves=8,
)
texts = documents.map(tomli_w.dumps) | st.text(max_size=60) | documents.map(lambda d: tomli_w.dumps(d)[:-3])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(texts)
def test_any_toml_text_loads_to_a_config_or_one_clean_config_error(tmp_path, text):
    path = tmp_path / "random.toml"
    path.write_text(text)
    try:
        config = load_config(path)
    except ConfigError as exc:
        message = str(exc)
        assert message.startswith(f"{path}: ") and "\n" not in message, message
    else:
        assert isinstance(config, Config)
