"""Property-based tests (hypothesis) of the parsers a user's text reaches: whatever the input, the
answer is a value or walkbench's own one-line error, never another exception."""

import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from walkbench.harness.spec import parse_param
from walkbench.harness.suite import KEYS, load
from walkbench.simulation import outputs
from walkbench.simulation.dataset import load_manifest
from walkbench.simulation.errors import WalkbenchError

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

#: JSON values of any shape, a few levels deep.
JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=10), children, max_size=4),
    max_leaves=20,
)


@SETTINGS
@given(st.text(max_size=60))
def test_a_param_flag_parses_or_is_one_config_error(text):
    try:
        key, _ = parse_param(text)
    except WalkbenchError as exc:
        assert "\n" not in str(exc)
    else:
        assert key == key.strip() and key


def test_a_param_flag_reads_true_and_false_as_a_suite_file_spells_them():
    assert parse_param("sigma_novelty=true") == ("sigma_novelty", True)
    assert parse_param("sigma_novelty=False") == ("sigma_novelty", False)
    assert parse_param("schedule=none") == ("schedule", "none")  # a schedule's name, not None
    assert parse_param("lr=1e-3") == ("lr", 0.001) and parse_param("optimizer=adamw") == ("optimizer", "adamw")


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value) if value == value and abs(value) != float("inf") else "nan"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return json.dumps(value)  # a TOML basic string is a JSON string


SCALAR = st.booleans() | st.integers(-(10**6), 10**6) | st.floats(-1e6, 1e6) | st.text(max_size=12)
VALUE = SCALAR | st.lists(SCALAR, max_size=4)
KEY = st.sampled_from([*KEYS, "param.lr", "param.C", "profile", "jobs", "name", "nonsense"])


@SETTINGS
@given(st.dictionaries(KEY, VALUE, max_size=6), st.dictionaries(KEY, VALUE, max_size=4))
def test_a_suite_file_loads_or_is_one_config_error(tmp_path, top, cell):
    lines = [f"{k} = {_toml_value(v)}" for k, v in top.items()] + ["[cells.c]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in cell.items()]
    path = tmp_path / "s.toml"
    path.write_text("\n".join(lines) + "\n")
    try:
        suite = load(str(path))
    except WalkbenchError as exc:
        assert "\n" not in str(exc).replace("\\n", "")
    else:
        assert suite.cells and all(c.spec.estimator for c in suite.cells)


@SETTINGS
@given(JSON)
def test_a_marker_of_any_content_is_a_record_or_none(tmp_path, document):
    (tmp_path / outputs.MARKER).write_text(json.dumps(document))
    record = outputs.read_record(tmp_path)
    assert record is None or (isinstance(record["kind"], str) and isinstance(record["files"], dict))
    assert outputs.remove(tmp_path / "missing") == []


REQUIRED = ("format", "key", "config", "seed", "hash", "features", "labels", "splits", "falls")


@SETTINGS
@given(st.fixed_dictionaries(dict.fromkeys(REQUIRED, JSON), optional={"walks": JSON, "files": JSON}))
def test_a_manifest_of_any_content_loads_or_is_one_dataset_error(tmp_path, document):
    (tmp_path / "manifest.json").write_text(json.dumps(document))
    try:
        load_manifest(tmp_path)
    except WalkbenchError as exc:
        assert "\n" not in str(exc)
