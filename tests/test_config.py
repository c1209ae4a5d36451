import math

from hypothesis import given, settings
from hypothesis import strategies as st

from skelevo.config import Config, load_config, parse_config
from skelevo.errors import ConfigError

DEFAULT = load_config().model_dump()

values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.floats(-100, 100), max_size=3),
)


def _keys(section: dict, prefix=()):
    for key, value in section.items():
        yield (*prefix, key)
        if isinstance(value, dict):
            yield from _keys(value, (*prefix, key))


KEYS = sorted(_keys(DEFAULT))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(KEYS + [("nonsense",), ("forces", "chii")]), values), max_size=4))
def test_any_document_gives_a_valid_config_or_one_clean_config_error(edits):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in DEFAULT.items()}
    for path, value in edits:
        target = data
        for part in path[:-1]:
            if not isinstance(target.get(part), dict):
                target[part] = {}
            target[part] = dict(target[part])
            target = target[part]
        target[path[-1]] = value
    try:
        config = parse_config(data, "hypothesis")
    except ConfigError as exc:
        message = str(exc)
        assert message.startswith("hypothesis: ") and "\n" not in message
    else:
        assert isinstance(config, Config)
        assert all(math.isfinite(x) for x in (config.physics.timestep, config.forces.dt))
