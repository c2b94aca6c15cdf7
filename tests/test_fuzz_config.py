"""The config loader takes arbitrary input and answers only with a config or a ConfigError."""

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cell.config import CellConfig, ConfigError, load_config, overlay

KEYS = [
    "task",
    "policy",
    "hand",
    "camera",
    "backend",
    "fake",
    "objects",
    "kind",
    "recovery",
    "name",
    "focal_px",
    "opening_mm",
    "seed",
    "run",
    "sim_speed",
    "helix",
    "rise_m",
    "x",
    "bogus",
]
scalars = st.one_of(
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True),
    st.booleans(),
    st.text(max_size=12),
    st.lists(st.integers(-5, 5), max_size=4),
)
tables = st.recursive(
    st.dictionaries(st.sampled_from(KEYS), scalars, max_size=4),
    lambda inner: st.dictionaries(st.sampled_from(KEYS), inner | scalars, max_size=4),
    max_leaves=12,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tables)
def test_arbitrary_tables_give_a_config_or_a_config_error(table):
    try:
        config = overlay(CellConfig(), table, source="fuzz").validate()
    except ConfigError as error:
        assert str(error)
    else:
        assert isinstance(config, CellConfig)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_arbitrary_text_files_give_a_config_or_a_config_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "cell.toml"
    path.write_text(text)
    try:
        load_config(path)
    except ConfigError as error:  # any other exception type fails the test
        assert str(error)
