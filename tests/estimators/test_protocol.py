"""The training protocol's pieces: the thesis's defaults, the schedules, clipping, the optimisers."""

import math

import numpy as np
import pytest
import torch
from torch import nn

from walkbench.check import make_data
from walkbench.estimators._torch import TorchEstimator, fit_module
from walkbench.estimators.lstm import LSTM
from walkbench.estimators.protocol import PLATEAU_FACTOR, PLATEAU_PATIENCE, TrainingProtocol, Updater


def _net() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(4, 8), nn.ReLU(), nn.Linear(8, 1))


def test_the_default_protocol_is_the_thesis_s():
    assert LSTM().protocol == TrainingProtocol()
    updater = Updater(_net(), TrainingProtocol(), epochs=40, batches_per_epoch=530)
    optimizer = updater.optimizer
    assert isinstance(optimizer, torch.optim.RMSprop)
    group = optimizer.param_groups[0]
    assert (group["lr"], group["alpha"], group["eps"], group["weight_decay"]) == (1e-3, 0.9, 1e-7, 0.0)
    assert updater.per_batch is None and updater.per_epoch is None


def test_adamw_takes_the_weight_decay():
    updater = Updater(_net(), TrainingProtocol(optimizer="adamw", weight_decay=0.01), epochs=2, batches_per_epoch=3)
    assert isinstance(updater.optimizer, torch.optim.AdamW)
    assert updater.optimizer.param_groups[0]["weight_decay"] == 0.01


def _step(updater: Updater, net: nn.Module, scale: float = 1.0) -> None:
    updater.zero_grad()
    (net(torch.ones(2, 4)).sum() * scale).backward()
    updater.step()


def test_cosine_falls_from_lr_to_zero_over_every_batch_of_the_fit():
    net = _net()
    updater = Updater(net, TrainingProtocol(lr=0.01, schedule="cosine"), epochs=2, batches_per_epoch=5)
    rates = [updater.lr]
    for _ in range(10):
        _step(updater, net)
        rates.append(updater.lr)
    assert rates[0] == 0.01
    assert all(b < a for a, b in zip(rates, rates[1:]))
    assert rates[5] == pytest.approx(0.005)  # half way: cos(pi / 2)
    assert rates[-1] == pytest.approx(0.0, abs=1e-12)


def test_plateau_halves_the_rate_once_the_validation_loss_stalls():
    updater = Updater(_net(), TrainingProtocol(lr=0.01, schedule="plateau"), epochs=20, batches_per_epoch=1)
    updater.end_epoch(1.0)
    for _ in range(PLATEAU_PATIENCE):
        updater.end_epoch(1.0)  # no better
        assert updater.lr == 0.01
    updater.end_epoch(1.0)
    assert updater.lr == pytest.approx(0.01 * PLATEAU_FACTOR)


@pytest.mark.parametrize("clip, bounded", [(0.5, True), (0.0, False)])
def test_clip_bounds_the_gradient_norm_before_the_step(clip, bounded):
    net = _net()
    updater = Updater(net, TrainingProtocol(clip=clip), epochs=1, batches_per_epoch=1)
    _step(updater, net, scale=1e4)
    norm = math.sqrt(sum(float((p.grad**2).sum()) for p in net.parameters()))
    assert (norm <= 0.5 + 1e-6) is bounded


def test_an_lstm_trains_with_the_tuned_protocol_and_records_its_rates():
    train, val = make_data(window=8)
    net = LSTM(width=8)._build(8, train.n_features, train.n_targets)
    history = fit_module(
        net,
        train,
        val,
        many_to_many=True,
        epochs=3,
        patience=3,
        batches_per_epoch=4,
        batch_size=8,
        protocol=TrainingProtocol(optimizer="adamw", lr=2e-3, weight_decay=1e-4, schedule="cosine", clip=1.0),
        seed=0,
        val_windows=32,
    )
    assert len(history["lr"]) == len(history["val_loss"]) == 3
    assert history["lr"][0] == 2e-3 and history["lr"][0] > history["lr"][1] > history["lr"][2] > 0
    assert np.isfinite(history["val_loss"]).all()


@pytest.mark.parametrize(
    "param, value, message",
    [
        ("optimizer", "sgd", "one of rmsprop, adamw"),
        ("schedule", "step", "one of none, cosine, plateau"),
        ("clip", -1.0, "in [0, 1e6]"),
        ("weight_decay", 2.0, "in [0, 1]"),
        ("device", "gpu", "one of auto, cpu, cuda"),
    ],
)
def test_protocol_parameters_are_checked(param, value, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[")):
        TorchEstimator.validate_params({param: value})


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA GPU")
def test_auto_takes_the_cpu_without_a_gpu_and_cuda_is_refused():
    from walkbench.estimators._torch import resolve_device

    assert resolve_device("auto") == torch.device("cpu") == resolve_device("cpu")
    with pytest.raises(RuntimeError, match="no CUDA GPU"):
        resolve_device("cuda")


def test_plateau_acts_within_a_short_early_stopping_patience():
    updater = Updater(_net(), TrainingProtocol(lr=0.01, schedule="plateau"), epochs=20, batches_per_epoch=1, patience=3)
    updater.end_epoch(1.0)
    updater.end_epoch(1.0)  # one epoch without a better loss: a third of the patience
    assert updater.lr == 0.01
    updater.end_epoch(1.0)
    assert updater.lr == pytest.approx(0.005)


@pytest.mark.parametrize("native, expected", [(True, "bfloat16"), (False, "float32")])
def test_auto_precision_is_bfloat16_only_where_native(monkeypatch, native, expected):
    from walkbench.estimators import precision

    monkeypatch.setattr(precision, "native_bfloat16", lambda device: native)
    cpu = torch.device("cpu")
    assert precision.resolve_precision("auto", cpu) == expected
    assert precision.resolve_precision("float32", cpu) == "float32"
    if native:
        assert precision.resolve_precision("bfloat16", cpu) == "bfloat16"
    else:
        with pytest.raises(ValueError, match="precision=bfloat16: .*use precision=auto"):
            precision.resolve_precision("bfloat16", cpu)
    with pytest.raises(ValueError, match="unknown precision"):
        precision.resolve_precision("half", cpu)


def test_native_bfloat16_needs_the_flags_and_kernels_above_avx2(monkeypatch):
    from walkbench.estimators import precision

    monkeypatch.setattr(precision, "_cpu_flags", lambda: frozenset({"avx2", "amx_bf16"}))
    monkeypatch.setattr(torch.backends.cpu, "get_cpu_capability", lambda: "AVX512")
    assert precision.native_bfloat16(torch.device("cpu"))
    monkeypatch.setattr(torch.backends.cpu, "get_cpu_capability", lambda: "AVX2")  # the kernels bench regress pins
    assert not precision.native_bfloat16(torch.device("cpu"))
    monkeypatch.setattr(torch.backends.cpu, "get_cpu_capability", lambda: "AVX512")
    monkeypatch.setattr(precision, "_cpu_flags", lambda: frozenset({"avx2", "avx512f"}))
    assert not precision.native_bfloat16(torch.device("cpu"))


@pytest.mark.parametrize("chosen", ["float32", "bfloat16"])
def test_a_network_records_where_and_in_what_it_trained_and_keeps_it_when_saved(tmp_path, chosen):
    from walkbench.estimators.precision import native_bfloat16

    train, val = make_data(window=8)
    if chosen == "bfloat16" and not native_bfloat16(torch.device("cpu")):
        # This CPU (an AMD EPYC, or AVX2 kernels held) would emulate it: refused before training.
        with pytest.raises(ValueError, match="precision=bfloat16: .*use precision=auto"):
            LSTM(**{**LSTM.test_params(), "precision": chosen}).fit(train, val)
        return
    model = LSTM(**{**LSTM.test_params(), "precision": chosen}).fit(train, val)
    assert (model.precision_, model.device_) == (chosen, "cpu")
    assert next(model.module_.parameters()).device.type == "cpu"  # it predicts on the CPU
    prediction = model.predict(val.X[:16])
    assert prediction.dtype == np.float64 and np.isfinite(prediction).all()
    model.save(tmp_path / "m")
    loaded = LSTM.load(tmp_path / "m")
    assert (loaded.precision_, loaded.device_) == (chosen, "cpu")
    np.testing.assert_array_equal(loaded.predict(val.X[:16]), prediction)
