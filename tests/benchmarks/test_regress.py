"""`bench regress`: the noise-sized rule, the baseline file's bad cases, the committed baseline, and a
real regression that fails while rounding differences do not."""

import json
from pathlib import Path

import pytest

from tests.helpers import one_line
from walkbench.cli import main
from walkbench.harness import numerics
from walkbench.harness.regress import NUMERICS, TOLERANCE, allowance, compare, load_baseline, measure_noise

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "results" / "baseline" / "quick.json"


def _baseline(noise=None, **metrics):
    return {
        "tolerance": dict(TOLERANCE),
        "metrics": {"lstm": metrics},
        "noise": {"lstm": noise or {k: 0.0 for k in metrics}},
    }


def test_a_change_within_k_times_its_noise_passes_and_beyond_it_fails():
    baseline = _baseline(noise={"slope.std": 0.002, "best_val_loss": 0.0}, **{"slope.std": 0.2, "best_val_loss": 0.5})
    k = TOLERANCE["k"]
    assert allowance(baseline, "lstm", "slope.std") == pytest.approx(k * 0.002)
    assert compare(baseline, {"lstm": {"slope.std": 0.2 + 0.9 * k * 0.002, "best_val_loss": 0.5}}) == []
    worse = compare(baseline, {"lstm": {"slope.std": 0.2 + 1.1 * k * 0.002, "best_val_loss": 0.5}})
    assert [w["metric"] for w in worse] == ["slope.std"]


def test_a_metric_rounding_never_moved_gets_the_relative_floor():
    baseline = _baseline(**{"best_val_loss": 0.5})
    assert allowance(baseline, "lstm", "best_val_loss") == pytest.approx(TOLERANCE["rel"] * 0.5)
    assert compare(baseline, {"lstm": {"best_val_loss": 0.5 * (1 + 0.5 * TOLERANCE["rel"])}}) == []
    assert len(compare(baseline, {"lstm": {"best_val_loss": 0.5 * (1 + 2 * TOLERANCE["rel"])}})) == 1


def test_better_is_never_a_regression_and_missing_always_is():
    baseline = _baseline(**{"slope.std": 0.2, "compliance.std": 0.3})
    assert compare(baseline, {"lstm": {"slope.std": 0.1, "compliance.std": 0.3}}) == []
    missing = compare(baseline, {})
    assert {w["change"] for w in missing} == {"missing"} and len(missing) == 2


def test_noise_is_the_cell_s_largest_relative_change_under_any_perturbation():
    reference = {"lstm": {"slope.std": 0.5, "best_val_loss": 0.3}, "mean": {"slope.std": 1.0}}
    perturbed = [
        {"lstm": {"slope.std": 0.501, "best_val_loss": 0.3}, "mean": {"slope.std": 1.0}},
        {"lstm": {"slope.std": 0.497, "best_val_loss": 0.3}, "mean": {"slope.std": 1.0}},
    ]
    noise = measure_noise(reference, perturbed)
    assert noise["lstm"]["slope.std"] == pytest.approx(0.003)  # 0.6 % of 0.5
    assert noise["lstm"]["best_val_loss"] == pytest.approx(0.006 * 0.3)  # the same 0.6 %, pooled
    assert noise["mean"]["slope.std"] == 0.0


@pytest.mark.parametrize(
    "content, needle",
    [
        (None, "does not exist"),
        ("{not json", "not valid JSON"),
        ('{"metrics": {}}', "malformed"),
        ("[1, 2]", "not a JSON object"),
        ('{"metrics": {}, "noise": {}, "tolerance": {"k": "x", "rel": 1e-4, "abs": 1e-6}}', "tolerance.k"),
        (
            '{"metrics": {"lstm": {"slope.std": "0.2"}}, "noise": {}, "tolerance": {"k": 4, "rel": 1e-4, "abs": 1e-6}}',
            "metrics.lstm",
        ),
        ('{"metrics": {}, "noise": {"lstm": [1]}, "tolerance": {"k": 4, "rel": 1e-4, "abs": 1e-6}}', "noise.lstm"),
    ],
)
def test_missing_or_malformed_baseline_is_one_line_and_exit_2(capsys, tmp_path, content, needle):
    path = tmp_path / "b.json"
    if content is not None:
        path.write_text(content)
    assert main(["regress", "--baseline", str(path)]) == 2
    err = capsys.readouterr().err
    assert needle in err and one_line(err)


def test_committed_baseline_records_its_data_numerics_and_noise():
    baseline = load_baseline(COMMITTED)
    cells = {"lstm", "mlp", "svm", "ekf", "mean"}
    assert set(baseline["metrics"]) == cells and set(baseline["noise"]) == cells
    for cell, metrics in baseline["metrics"].items():
        assert "slope.std" in metrics and "compliance.std" in metrics
        assert set(baseline["noise"][cell]) == set(metrics)
    assert len(baseline["dataset_hash"]) == 64
    for key in ("cpu", "numpy", "torch", "torch_capability", "numpy_avx512_kernels"):
        assert key in baseline["numerics"]
    assert numerics.pinned_in_effect(baseline["numerics"]) and baseline["numerics"]["torch_threads"] == 1
    assert len(baseline["noise_runs"]) == 4  # the reference and three perturbations
    # Rounding moves the trained networks' metrics; the estimators without training it does not.
    assert max(baseline["noise"]["lstm"].values()) > 0.0
    assert max(baseline["noise"]["mean"].values()) == 0.0


DEGRADED = """
name = "regress-degraded"
window = 30
features = "all"
targets = "both"
trials = 1

[cells.lstm]
estimator = "lstm"
width = 4

[cells.mlp]
estimator = "mlp"
width = 4
"""


@pytest.fixture(scope="module")
def degraded(tmp_path_factory):
    """The committed baseline's lstm and mlp cells, and a suite whose lstm and mlp have 4 units a layer
    instead of 128: the LSTM's gate is the tightest, the MLP's the loosest (its noise is the largest)."""
    folder = tmp_path_factory.mktemp("degraded")
    baseline = json.loads(COMMITTED.read_text())
    for table in ("metrics", "noise"):
        baseline[table] = {cell: baseline[table][cell] for cell in ("lstm", "mlp")}
    (folder / "baseline.json").write_text(json.dumps(baseline))
    (folder / "degraded.toml").write_text(DEGRADED)
    return folder


def test_the_pins_keep_the_numpy_kernels_the_caller_switched_off(monkeypatch):
    # A process started with numpy's AVX-512 kernels off sees them as absent; its child keeps them off.
    monkeypatch.setattr(numerics, "numpy_avx512_targets", lambda: [])
    env = numerics.pinned_env({"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL"})
    assert env["NPY_DISABLE_CPU_FEATURES"] == "X86_V4 AVX512_ICL" and env["ATEN_CPU_CAPABILITY"] == "avx2"
    monkeypatch.setattr(numerics, "numpy_avx512_targets", lambda: ["X86_V4", "AVX512_SPR"])
    kept = numerics.pinned_env({"NPY_DISABLE_CPU_FEATURES": "X86_V4"})  # each name once
    assert kept["NPY_DISABLE_CPU_FEATURES"] == "X86_V4 AVX512_SPR"
    assert numerics.pinned_env({})["NPY_DISABLE_CPU_FEATURES"] == "X86_V4 AVX512_SPR"


def test_a_degraded_estimator_fails_with_exit_1_and_the_table(capsys, degraded):
    argv = [
        "regress",
        "--baseline",
        str(degraded / "baseline.json"),
        "--suite",
        str(degraded / "degraded.toml"),
        "--out",
        str(degraded / "run"),
    ]
    assert main(argv) == 1
    out = capsys.readouterr().out
    assert "metrics regressed" in out
    for cell in ("lstm", "mlp"):
        rows = [line.split() for line in out.splitlines() if line.startswith(f"{cell} ") and "." in line.split()[1]]
        assert {"slope.std", "compliance.std"} <= {row[1] for row in rows}, out
    assert "the data changed" not in out
    # The run computed with the pinned kernels, in a process of its own.
    run_numerics = json.loads((degraded / "run" / NUMERICS).read_text())
    assert numerics.pinned_in_effect(run_numerics) and run_numerics["torch_threads"] == 1


def test_other_data_is_named_before_the_metrics(capsys, degraded):
    baseline = json.loads((degraded / "baseline.json").read_text())
    baseline["dataset_hash"] = "0" * 64
    path = degraded / "other-data.json"
    path.write_text(json.dumps(baseline))
    argv = [
        "regress",
        "--baseline",
        str(path),
        "--suite",
        str(degraded / "degraded.toml"),
        "--out",
        str(degraded / "run"),
    ]  # the cells are cached by now: no training
    assert main(argv) == 1
    lines = capsys.readouterr().out.splitlines()
    first = next(k for k, line in enumerate(lines) if "the data changed, not an estimator" in line)
    table = next(k for k, line in enumerate(lines) if "metrics regressed" in line)
    assert first < table


@pytest.mark.parametrize("content", ["my notes\n", '{"metrics": {}}', "[]"])
def test_update_never_overwrites_a_file_that_is_not_a_baseline(capsys, tmp_path, content):
    path = tmp_path / "notes.json"
    path.write_text(content)
    assert main(["regress", "--update", "--baseline", str(path)]) == 2
    err = capsys.readouterr().err
    assert "not a walkbench baseline" in err and len(err.strip().splitlines()) == 1
    assert path.read_text() == content


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--out", "/proc/walkbench-test"], "--out /proc/walkbench-test cannot be written"),
        (
            ["--update", "--baseline", "/proc/walkbench-test/b.json"],
            "--baseline /proc/walkbench-test cannot be written",
        ),
    ],
)
def test_an_impossible_regress_output_fails_before_the_suite(capsys, monkeypatch, argv, needle):
    from walkbench.harness import regress

    monkeypatch.setattr(regress, "run_in_child", lambda *a, **k: pytest.fail("work started before the check"))
    argv = ["--baseline", str(COMMITTED), *argv]  # a later --baseline wins
    assert main(["regress", *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and one_line(err)


def test_a_regress_cell_is_never_a_plain_suite_s_cell():
    """The kernels and threads are part of a regress cell's cache key; a plain suite's key is as before."""
    from walkbench.harness.spec import RunSpec
    from walkbench.harness.suite_runner import cell_key

    spec = RunSpec(estimator="lstm", profile="quick")
    plain = cell_key(spec, "d" * 64, "v1")
    assert cell_key(spec, "d" * 64, "v1", None) == plain
    pinned = cell_key(spec, "d" * 64, "v1", "pinned kernels, 1 thread(s)")
    assert pinned != plain != cell_key(spec, "d" * 64, "v1", "native kernels, 2 thread(s)") != pinned


def test_an_interrupted_regress_stops_its_child(processes):
    """Ctrl-C or SIGTERM (the CLI makes both a KeyboardInterrupt) stops the child, also a silent one."""
    import os
    import signal
    import sys

    from walkbench.harness import regress

    def interrupt(*_):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, 1.0)
    try:
        with pytest.raises(KeyboardInterrupt):
            regress._stream([sys.executable, "-c", "import time; time.sleep(120)  # walkbench-test-child"], None)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)

    def cmdline(pid):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as handle:
                return handle.read()
        except OSError:
            return b""

    left = [p for p in processes.descendants(os.getpid()) if b"walkbench-test-child" in cmdline(p)]
    assert not left, "the child outlived the interrupt"


def test_the_default_baseline_is_the_checkouts_whatever_the_working_directory(tmp_path, monkeypatch):
    from walkbench.harness import regress

    monkeypatch.chdir(tmp_path)  # no results/ here: a path relative to the working directory would miss
    root = Path(regress.__file__).resolve().parents[2]
    assert regress.DEFAULT_BASELINE == root / "results" / "baseline" / "quick.json"
    assert regress.load_baseline(regress.DEFAULT_BASELINE)["suite"] == "regress"
