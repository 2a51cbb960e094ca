"""RunSpec as the one declaration: the CLI flags, the suite keys and the checks derive from its fields;
the typed records write back exactly the documents they read."""

import dataclasses
import math

import pytest

from walkbench.cli import build_parser, main
from walkbench.harness import suite as suite_module
from walkbench.harness.records import TRIAL_METRICS, CellRecord, ResultRow, RunResult, result_rows
from walkbench.harness.spec import RunSpec, from_flags, run_flags, suite_flags
from walkbench.simulation.errors import ConfigError
from walkbench.simulation.vocabulary import FEATURE_GROUPS, PROFILES, TARGET_SETS


def _run_actions():
    parser = build_parser()
    run = next(a for a in parser._subparsers._group_actions if a.dest == "command").choices["run"]
    return {a.dest: a for a in run._actions if a.dest not in ("help", "force")}  # --force: an action, not the spec


def test_the_suite_keys_are_the_spec_fields_marked_suite_less_those_the_suite_command_sets():
    assert list(suite_module.KEYS) == [
        "estimator",
        "window",
        "width",
        "features",
        "targets",
        "label",
        "trials",
        "seed",
        "epochs",
        "patience",
    ]
    assert {f.key: f.type for f in suite_flags()} == suite_module.KEYS
    assert not {"profile", "data", "threads", "out", "params"} & set(suite_module.KEYS)


def test_every_spec_field_is_a_run_flag_with_the_fields_default_and_type():
    actions = _run_actions()
    fields = {f.name: f for f in dataclasses.fields(RunSpec)}
    assert [f.dest for f in run_flags()] == list(actions)  # every flag, in the order of --help
    assert {f.name for f in run_flags()} == set(fields)
    defaults = RunSpec(estimator="x")
    for flag in run_flags():
        action = actions[flag.dest]
        assert action.option_strings == [flag.option]
        if flag.name == "estimator":
            assert action.required
        elif flag.name == "params":
            assert flag.option == "--param" and action.default == [] and action.metavar == "KEY=VALUE"
        else:
            assert not action.required and action.default == getattr(defaults, flag.name)
            assert action.type is flag.type
    parsed = build_parser().parse_args(["run", "--estimator", "x"])
    assert from_flags(vars(parsed)) == defaults


def test_flags_reach_the_spec_by_name_and_params_repeat():
    parsed = build_parser().parse_args(
        ["run", "--estimator", "mlp", "--window", "7", "--targets", "slope", "--epochs", "3"]
        + ["--param", "lr=1e-3", "--param", "C=3", "--threads", "2", "--out", "o"]
    )
    spec = from_flags(vars(parsed))
    assert spec == RunSpec(
        estimator="mlp", window=7, targets="slope", epochs=3, params={"lr": 1e-3, "C": 3}, threads=2, out="o"
    )


def test_a_missing_estimator_or_a_non_number_is_refused_by_the_parser(capsys):
    assert main(["run"]) == 2
    assert "--estimator" in capsys.readouterr().err
    assert main(["run", "--estimator", "mean", "--window", "x"]) == 2
    assert "--window: invalid int value" in capsys.readouterr().err


@pytest.mark.parametrize("flag", [f for f in run_flags() if f.declared.low is not None], ids=lambda f: f.name)
def test_every_bounded_field_is_checked_naming_it_and_its_range(flag):
    high = flag.declared.high(RunSpec(estimator="x")) if callable(flag.declared.high) else flag.declared.high
    for bad in (flag.declared.low - 1, high + 1, 2.5, True):
        with pytest.raises(ConfigError) as info:
            RunSpec(estimator="x", **{flag.name: bad}).validate()
        assert str(info.value).startswith(f"{flag.name} must be a whole number in [{flag.declared.low}, ")
        assert repr(bad) in str(info.value)
    RunSpec(estimator="x", **{flag.name: high}).validate()
    if flag.optional:
        RunSpec(estimator="x", **{flag.name: None}).validate()


def test_the_seed_range_leaves_room_for_every_trial():
    RunSpec(estimator="x", trials=3, seed=2**32 - 3).validate()
    with pytest.raises(ConfigError, match=r"seed must be a whole number in \[0, 2\*\*32 - trials\]"):
        RunSpec(estimator="x", trials=3, seed=2**32 - 2).validate()


@pytest.mark.parametrize(
    "name, noun, known",
    [
        ("features", "feature group", FEATURE_GROUPS),
        ("targets", "targets", TARGET_SETS),
        ("profile", "profile", PROFILES),
    ],
)
def test_choices_come_from_the_vocabulary(name, noun, known):
    for value in known:
        RunSpec(estimator="x", **{name: value}).validate()
    with pytest.raises(ConfigError) as info:
        RunSpec(estimator="x", **{name: "nope"}).validate()
    assert str(info.value) == f"unknown {noun} 'nope'; known: {', '.join(known)}"


@pytest.mark.parametrize("flag", suite_flags(), ids=lambda f: f.name)
def test_a_suite_value_of_the_wrong_type_is_refused_naming_the_key(tmp_path, flag):
    bad, toml = ("x", '"x"') if flag.type is int else (3, "3")
    base = "" if flag.key == "estimator" else 'estimator = "mean"\n'
    path = tmp_path / "s.toml"
    path.write_text(f"{base}{flag.key} = {toml}\n")
    with pytest.raises(ConfigError) as info:
        suite_module.load(str(path))
    expected = "expected a whole number" if flag.type is int else "expected a string"
    assert f"{path}: {flag.key} = {bad!r}: {expected}" == str(info.value)


@pytest.mark.parametrize("flag", [f for f in suite_flags() if f.declared.low is not None], ids=lambda f: f.name)
def test_a_suite_value_out_of_range_is_refused_naming_the_cell_and_key(tmp_path, flag):
    path = tmp_path / "s.toml"
    path.write_text(f'estimator = "mean"\n[cells.c]\n{flag.key} = {flag.declared.low - 1}\n')
    with pytest.raises(ConfigError) as info:
        suite_module.load(str(path))
    assert f"cell 'c': {flag.key} must be a whole number in [{flag.declared.low}, " in str(info.value)


def _metrics():
    return {"mean": 0.1, "std": 1.0, "std_far": None, "share_near": 0.0}


def _document():
    trial = {
        "seed": 4,
        "epochs": 2,
        "best_epoch": 1,
        "best_val_loss": 0.5,
        "val_loss_last_step": 0.6,
        "train_seconds": 1.25,
        "test_seconds": 0.25,
        "epoch_train_seconds": [0.5, 0.75],
        "history": {"train_loss": [1.0, 0.9], "val_loss": [0.7, 0.5]},
        "test": {"slope": _metrics(), "compliance": _metrics()},
    }
    spec = RunSpec(estimator="mlp", trials=2, seed=4, params={"lr": 0.01}).to_dict()
    return {
        "spec": {**spec, "dataset_hash": "abc", "dataset": "/d"},
        "estimator": {
            "name": "mlp",
            "class": "walkbench.estimators.mlp:MLP",
            "params": {"lr": 0.01},
            "not_applicable": [],
        },
        "n_params": 12,
        "n_params_counting": "PyTorch (LSTM/GRU keep two bias vectors a gate)",
        "trials": [trial, {**trial, "seed": 5, "best_val_loss": 0.4}],
        "selected_trial": 1,
        "test": trial["test"],
        "n_test": 9,
        "predict_us_per_window": 3.5,
        "timing": {"threads": 1, "load_1min": 0.5, "cores": 2},
        "scaling": {"feature_mean": [0.0]},
        "code_version": "v",
        "notes": {"slope.std_far": "no test window farther than 0.5 m from a segment boundary"},
        "online": {
            "modes": ["exact"],
            "budget_us": 1e6 / 30,
            "exact": {
                "latency_us": {"p50": 80.0, "p99": 120.0},
                "detection_delay_s": {
                    "slope": {"median": 0.5, "p90": 1.0, "censored": 1, "n_boundaries": 4, "n_left_out": 0}
                },
                "std": {"slope": 0.2},
                "std_by_time_since_boundary": {"edges_s": [0.0, 1.0], "slope": [0.3]},
                "coverage_95": {"slope": 0.95},
            },
        },
    }


def test_a_run_document_reads_back_and_writes_the_same_keys_in_the_same_order():
    document = _document()
    result = RunResult.from_document(document)
    assert result.selected.seed == 5 and result.test is result.trials[1].test and result.dataset_hash == "abc"
    written = result.to_document()
    assert written == document and list(written) == list(document)
    assert [list(t) for t in written["trials"]] == [list(t) for t in document["trials"]]
    assert result.run_spec() == RunSpec(estimator="mlp", trials=2, seed=4, params={"lr": 0.01})
    # A run written before the online coverage was measured reads back with none.
    del document["online"]["exact"]["coverage_95"]
    assert RunResult.from_document(document).online.by_mode["exact"].coverage_95 == {}


def test_a_cell_record_leaves_out_what_its_status_does_not_have():
    spec = RunSpec(estimator="svm").to_dict()
    ok = CellRecord("a", spec, "k1", "ok", seconds=1.5, files={"metrics.json": "0" * 64})
    assert list(ok.to_document()) == ["name", "spec", "key", "status", "seconds", "files"]
    failed = CellRecord("b", spec, "k2", "failed", error="E: x", traceback="tb", seconds=0.1)
    assert list(failed.to_document()) == ["name", "spec", "key", "status", "error", "traceback", "seconds"]
    assert CellRecord.from_document(failed.to_document()) == failed
    assert failed.summary() == {
        "name": "b",
        "key": "k2",
        "status": "failed",
        "reason": None,
        "error": "E: x",
        "seconds": 0.1,
    }


def test_result_rows_carry_the_spec_columns_and_each_trials_seed():
    document = _document()
    cell = CellRecord(
        "c", {k: v for k, v in document["spec"].items() if k not in ("dataset_hash", "dataset")}, "k", "ok"
    )
    rows = result_rows(cell, RunResult.from_document(document))
    assert len(rows) == 2 * (len(TRIAL_METRICS) + 1 + 2 * 4)
    first = rows[0].to_row()
    assert list(first)[:3] == ["cell", "status", "estimator"] and list(first)[-5:] == [
        "trial",
        "selected",
        "target",
        "metric",
        "value",
    ]
    assert "out" not in first and "data" not in first and "threads" not in first
    assert first["params"] == '{"lr": 0.01}' and first["seed"] == 4 and rows[-1].to_row()["seed"] == 5
    per_trial = len(rows) // 2
    assert [r.selected for r in rows] == [False] * per_trial + [True] * per_trial
    assert math.isnan(next(r.value for r in rows if r.metric == "std_far"))
    (skipped,) = result_rows(CellRecord("s", cell.spec, "k", "skipped", reason="r"), None)
    assert skipped == ResultRow("s", "skipped", skipped.spec) and "selected" not in skipped.to_row()
    assert skipped.to_row()["trial"] == -1 and math.isnan(skipped.to_row()["value"])
