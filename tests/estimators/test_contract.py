"""The declared estimator contract: fitting with or without ``progress``, the public parameter names,
the parameter counting note, torch's thread count kept inside the torch estimators, and the run
flags mapped onto parameters by name."""

import subprocess
import sys

import numpy as np
import pytest

from walkbench.check import make_data
from walkbench.estimators import registry
from walkbench.estimators.base import BaseEstimator, fit_accepts_progress, fit_estimator
from walkbench.harness.estimator_params import estimator_params
from walkbench.harness.spec import RunSpec


class _NoProgress(BaseEstimator):
    """A plugin written to ``fit(self, train, val)``: no ``progress`` keyword."""

    name = "no-progress"

    def __init__(self, *, seed: int = 0):
        self.seed = seed

    def fit(self, train, val):
        self.fitted_ = True
        return self


class _WithProgress(_NoProgress):
    name = "with-progress"

    def fit(self, train, val, *, progress=False):
        self.progress_ = progress
        self.fitted_ = True
        return self


def test_fit_estimator_passes_progress_only_to_a_fit_that_takes_it():
    quiet = _NoProgress()
    assert not fit_accepts_progress(quiet)
    assert fit_estimator(quiet, None, None, progress=print) is quiet and quiet.fitted_

    def bar_factory(total, desc, unit):
        raise AssertionError("not called in this test")

    chatty = _WithProgress()
    assert fit_accepts_progress(chatty)
    assert fit_estimator(chatty, None, None, progress=bar_factory) is chatty
    assert chatty.progress_ is bar_factory


@pytest.mark.parametrize("name", list(registry.BUILTIN))
def test_every_builtin_fit_takes_progress_keyword_only(name):
    import inspect

    cls = registry.load(name)
    parameters = inspect.signature(cls.fit).parameters
    assert list(parameters)[:3] == ["self", "train", "val"]
    assert parameters["progress"].kind is inspect.Parameter.KEYWORD_ONLY and parameters["progress"].default is False


def test_param_names_is_public_and_the_private_spelling_still_answers():
    cls = registry.load("svm")
    assert cls.param_names() == cls._param_names() == sorted(cls().get_params())


@pytest.mark.parametrize(
    "name, counting",
    [
        ("lstm", "PyTorch (LSTM/GRU keep two bias vectors a gate)"),
        ("gru", "PyTorch (LSTM/GRU keep two bias vectors a gate)"),
        ("mlp", "PyTorch (LSTM/GRU keep two bias vectors a gate)"),
        ("ekf", None),
        ("svm", None),
        ("mean", None),
    ],
)
def test_each_builtin_declares_how_it_counts_parameters(name, counting):
    assert registry.load(name).n_params_counting == counting


@pytest.mark.parametrize(
    "name, flags, not_applicable",
    [
        ("mean", {}, ["width", "window", "features"]),
        ("svm", {}, ["width"]),
        ("ekf", {}, ["width"]),
        ("ekf", {"epochs": 5, "patience": 2, "threads": 1}, ["width", "epochs", "patience"]),
        ("mlp", {}, []),
        ("lstm", {"epochs": 5, "threads": 1}, []),
    ],
)
def test_run_flags_set_the_parameters_of_the_same_name_or_are_not_applicable(name, flags, not_applicable):
    spec = RunSpec(estimator=name, profile="quick", width=16, **flags)
    params, listed = estimator_params(registry.load(name), spec)
    assert listed == not_applicable
    declared = set(registry.load(name).param_names())
    for flag in ("width", "epochs", "patience", "threads"):
        value = getattr(spec, flag)
        if flag in declared and value is not None:
            assert params[flag] == value
        elif flag not in declared:
            assert flag not in params


def test_threads_and_device_are_parameters_of_the_estimators_that_use_them():
    torch_estimators = ("lstm", "gru", "mlp", "tcn")
    for name in registry.BUILTIN:
        names = registry.load(name).param_names()
        assert ("threads" in names) == (name in (*torch_estimators, "rocket")), name  # rocket: numba and BLAS
        assert ("device" in names) == (name in torch_estimators), name


def test_a_torch_estimator_sets_its_threads_while_it_works_and_restores_them():
    import torch

    from walkbench.estimators.lstm import LSTM

    train, val = make_data(window=3)
    before = torch.get_num_threads()
    wanted = 1 if before != 1 else 2
    seen = []

    def progress(total, desc, unit):
        seen.append(torch.get_num_threads())  # called inside fit

        class Bar:
            def update(self, n=1):
                seen.append(torch.get_num_threads())

            def set_postfix(self, **values):
                pass

            def close(self):
                pass

        return Bar()

    estimator = LSTM(**LSTM.test_params(), threads=wanted).fit(train, val, progress=progress)
    assert seen and set(seen) == {wanted}
    assert torch.get_num_threads() == before
    estimator.predict(train.X)
    assert torch.get_num_threads() == before
    seen.clear()
    LSTM(**LSTM.test_params()).fit(train, val, progress=progress)  # threads None: torch's own setting
    assert set(seen) == {before}


def test_the_same_seed_gives_the_same_bytes_whether_threads_is_given_or_set_by_the_caller():
    """``threads=n`` inside fit gives what ``torch.set_num_threads(n)`` around it gave (the runner did so)."""
    import torch

    from walkbench.estimators.lstm import LSTM

    train, val = make_data(window=3)
    inside = LSTM(**LSTM.test_params(), threads=1).fit(train, val).predict(train.X)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        outside = LSTM(**LSTM.test_params()).fit(train, val).predict(train.X)
    finally:
        torch.set_num_threads(before)
    assert np.array_equal(inside, outside)


def test_the_runner_and_the_svm_never_import_torch():
    code = (
        "import sys\n"
        "import walkbench.harness.runner, walkbench.harness.estimator_params\n"
        "from walkbench.check import make_data\n"
        "from walkbench.estimators.svm import SVM\n"
        "train, val = make_data(window=3)\n"
        "SVM(**SVM.test_params()).fit(train, val).predict(train.X)\n"
        "print('torch' in sys.modules)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"


def test_a_network_s_input_shape_is_its_one_record_and_a_file_that_contradicts_it_is_refused(tmp_path):
    import json

    from walkbench.estimators.mlp import MLP
    from walkbench.estimators.shape import InputShape

    train, val = make_data(window=3)
    fitted = MLP(**MLP.test_params()).fit(train, val)
    assert fitted.input_shape_ == InputShape(3, train.n_features, train.n_targets)
    assert not hasattr(fitted, "shape_")
    fitted.save(tmp_path / "m")
    assert MLP.load(tmp_path / "m").input_shape_ == fitted.input_shape_
    doc = json.loads((tmp_path / "m" / "estimator.json").read_text())
    doc["input"] = {**doc["input"], "window": 7}  # edited: the weights are of a window of 3
    (tmp_path / "m" / "estimator.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="disagrees with the model's state"):
        MLP.load(tmp_path / "m")
