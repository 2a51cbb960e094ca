"""``bench regress``: run a small quick-profile suite and compare its accuracy with a committed baseline.

How a regression is told from rounding. The same seeded run gives other last bits on another CPU
(torch and numpy pick other SIMD kernels there) or with another thread count (reductions run in
another order), and training amplifies them: a quick LSTM's error sigma moves in the fourth digit.
Two things keep an honest rounding difference from failing:

1. Pinned numerics. Every regress run is a fresh process with torch and numpy held to their AVX2
   kernels (``walkbench.harness.numerics``) and one torch thread, so an AVX-512 machine computes what an
   AVX2 machine does, whatever its core count. The data is the same on every x86-64 CPU anyway.
2. Tolerances from measured noise. ``--update`` runs the suite again under perturbed numerics
   (``NOISE_RUNS``: another thread count, the native kernels) and stores, per metric, its rounding
   noise: the largest relative change any perturbation made to the cell's metrics, times the
   metric. A metric regresses when it exceeds the baseline by more than ``k`` times its noise, with
   a floor of ``rel`` times its value for cells that rounding does not move (the mean baseline;
   deterministic fits).

Every gated metric is an error or a loss: lower is better. Timings are shown, never gated.
The baseline also records the dataset's hash and the numerics it was made with: when the data
changed, regress says so first, since then every metric moves and no estimator is to blame.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
from pathlib import Path

from walkbench.simulation import cache, jsonio, outputs
from walkbench.simulation.errors import ConfigError, WalkbenchError

from . import numerics
from .suite_files import RESULTS

_CHECKOUT = Path(__file__).resolve().parents[2]
#: The committed baseline of the checkout this code runs from, whatever the working directory; an
#: install that is not a checkout (no ``results/`` beside the packages) looks in the working directory.
DEFAULT_BASELINE = (_CHECKOUT if (_CHECKOUT / "results").is_dir() else Path()) / "results" / "baseline" / "quick.json"
SUITE = "regress"
GATED = ("best_val_loss", "std", "rmse", "mae")
NUMERICS = "numerics.json"  # what the run's process computed with, written beside its suite.json
THREADS = 1  # torch threads in the reference run: the same on a 2-core and a 64-core machine
TOLERANCE = {"k": 4.0, "rel": 1e-4, "abs": 1e-6}
#: The perturbations ``--update`` measures rounding noise under: (label, pinned kernels, threads).
NOISE_RUNS = (
    ("AVX2 kernels, 2 threads", True, 2),
    ("native kernels, 1 thread", False, 1),
    ("native kernels, 2 threads", False, 2),
)
RULE = "lower is better; a metric regresses when now > baseline + max(k * noise, rel * |baseline|, abs)"


# -- running the suite in a process of its own --------------------------------------------------
def run_in_child(suite: str, folder: Path, *, pinned: bool, threads: int, force: bool) -> dict:
    """Run ``suite`` (quick profile, one job) into ``folder`` in a fresh process; return its numerics.

    A fresh process because the kernel pins only act on a process that loads numpy and torch after
    they are set. Its output passes through; a user error it reports becomes ours (one line, exit 2).
    """
    env = numerics.pinned_env() if pinned else None
    argv = [
        sys.executable,
        "-m",
        "walkbench.harness.regress",
        "--child",
        suite,
        str(folder),
        str(threads),
        "force" if force else "reuse",
        "pinned" if pinned else "native",
    ]
    code, error = _stream(argv, env)
    if code == 2 and error:
        raise ConfigError(error)
    if code != 0:
        raise RuntimeError(f"the regress run in {folder} failed (exit code {code})")
    return json.loads((folder / NUMERICS).read_text())


def _stream(argv: list[str], env: dict | None) -> tuple[int, str | None]:
    """Run ``argv``, passing its output through; return its exit code and the user error it reported.

    Interrupted (Ctrl-C, SIGTERM), it stops the child before it lets the interrupt go on: a child
    left running would go on training and writing into the folder after the command ended.
    """
    sys.stdout.flush()
    errors: list[str] = []
    with subprocess.Popen(argv, env=env, stderr=subprocess.PIPE, text=True) as child:
        # The child's stderr is read on a thread and its exit is waited for here: a worker process the
        # child left behind can hold the pipe open after the child is gone, and must not hang us.
        reader = threading.Thread(target=_forward, args=(child.stderr, errors), daemon=True)
        reader.start()
        try:
            code = child.wait()
        except BaseException:
            child.terminate()
            try:
                child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
            raise
        reader.join(timeout=5)
    return code, errors[-1] if errors else None


def _forward(stream, errors: list[str]) -> None:
    """Copy the child's stderr to ours, keeping its ``bench: error:`` lines apart."""
    try:
        for line in stream:
            if line.startswith("bench: error: "):
                errors.append(line.removeprefix("bench: error: ").strip())
            else:
                sys.stderr.write(line)
    except (OSError, ValueError):  # the pipe was closed under us: the child is gone
        pass


def _child(argv: list[str]) -> int:
    """The child process: run the suite, then record the numerics that were in effect."""
    suite, out, threads, mode, kernels = argv
    from .suite_runner import run_suite

    try:
        # The kernels and thread count are part of each cell's cache key: a cell that a plain
        # `bench suite` computed into the same folder is never taken for a pinned one.
        folder = run_suite(
            suite,
            profile="quick",
            jobs=1,
            threads=int(threads),
            out=out,
            force=mode == "force",
            device="cpu",  # the kernels pinned are the CPU's
            numerics=f"{kernels} kernels, {threads} thread(s)",
        )
    except WalkbenchError as exc:
        print(f"bench: error: {exc}", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(int(threads))  # as the cells ran, also when every cell was cached
    jsonio.write(folder / NUMERICS, numerics.in_effect())
    outputs.record(folder, outputs.SUITE, NUMERICS)
    return 0


# -- reading results -----------------------------------------------------------------------------
def current_metrics(folder: Path) -> tuple[dict, dict, str]:
    """(metrics, train seconds, dataset hash) of a finished regress suite.

    The metrics are keyed ``cell`` -> ``target.metric``."""
    import pandas as pd

    suite_doc = json.loads((folder / "suite.json").read_text())
    failed = [
        f"{c['name']} ({c['status']}: {c.get('error') or c.get('reason')})"
        for c in suite_doc["cells"]
        if c["status"] != "ok"
    ]
    if failed:
        raise RuntimeError(f"regress cells did not finish: {'; '.join(failed)}")
    frame = pd.read_parquet(folder / RESULTS)
    frame = frame[frame["selected"] == True]  # noqa: E712
    values: dict[str, dict[str, float]] = {}
    timings: dict[str, float] = {}
    for cell, part in frame.groupby("cell"):
        for _, row in part.iterrows():
            if row["metric"] == "train_seconds":
                timings[cell] = round(float(row["value"]), 2)
            elif row["metric"] in GATED:
                key = row["metric"] if pd.isna(row["target"]) else f"{row['target']}.{row['metric']}"
                values.setdefault(cell, {})[key] = float(row["value"])
    return values, timings, suite_doc["dataset_hash"]


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def load_baseline(path: Path) -> dict:
    """Read and check a baseline file; ``ConfigError`` (one line) when it is missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"baseline {path} does not exist (make one with `bench regress --update`)")
    try:
        baseline = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"baseline {path} is not valid JSON ({getattr(exc, 'msg', exc)})") from None
    problem = _baseline_problem(baseline)
    if problem:
        raise ConfigError(f"baseline {path} is malformed: {problem} (rewrite it with `bench regress --update`)")
    return baseline


def _replaceable_baseline(path: Path) -> dict | None:
    """For ``--update``: the baseline it replaces (any format), None if there is none; ``ConfigError`` if
    the file is not a walkbench baseline, which is never overwritten."""
    if not path.exists():
        return None
    try:
        document = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        document = None
    if not (isinstance(document, dict) and "suite" in document and isinstance(document.get("metrics"), dict)):
        raise ConfigError(
            f"{path} is not a walkbench baseline; --update will not overwrite it (choose another --baseline)"
        )
    return document


def _baseline_problem(baseline) -> str | None:
    if not isinstance(baseline, dict):
        return "it is not a JSON object"
    for key in ("metrics", "noise", "tolerance"):
        if not isinstance(baseline.get(key), dict):
            return f"it needs '{key}' as an object"
    tolerance = baseline["tolerance"]
    for key in TOLERANCE:
        if not _number(tolerance.get(key)) or tolerance[key] < 0:
            return f"tolerance.{key} must be a number >= 0"
    for table in ("metrics", "noise"):
        for cell, entries in baseline[table].items():
            if not isinstance(entries, dict) or not all(_number(v) for v in entries.values()):
                return f"{table}.{cell} must map metric names to numbers"
    timings = baseline.get("timings_seconds_not_gated", {})
    if not isinstance(timings, dict) or not all(_number(v) for v in timings.values()):
        return "timings_seconds_not_gated must map cells to seconds"
    return None


# -- the rule ------------------------------------------------------------------------------------
def allowance(baseline: dict, cell: str, key: str) -> float:
    """How far above its baseline value a metric may go: max(k * noise, rel * |value|, abs)."""
    tolerance = baseline["tolerance"]
    old = baseline["metrics"][cell][key]
    noise = baseline["noise"].get(cell, {}).get(key, 0.0)
    return max(tolerance["k"] * noise, tolerance["rel"] * abs(old), tolerance["abs"])


def compare(baseline: dict, values: dict) -> list[dict]:
    """Every gated metric that got worse than the baseline allows (or went missing)."""
    worse = []
    for cell, expected in baseline["metrics"].items():
        for key, old in expected.items():
            new = values.get(cell, {}).get(key)
            allowed = allowance(baseline, cell, key)
            if new is None:
                worse.append(
                    {"cell": cell, "metric": key, "baseline": old, "now": None, "allowed": allowed, "change": "missing"}
                )
            elif new > old + allowed:
                worse.append(
                    {
                        "cell": cell,
                        "metric": key,
                        "baseline": old,
                        "now": new,
                        "allowed": allowed,
                        "change": f"+{(new - old) / abs(old) * 100:.3f} %" if old else f"+{new - old:.3g}",
                    }
                )
    return worse


def measure_noise(reference: dict, perturbed: list[dict]) -> dict:
    """Per metric, its rounding noise: the cell's largest relative change under any perturbation,
    over all of the cell's metrics, times the metric's own value.

    Pooled over a cell because rounding moves the whole trained model: which of its metrics moves
    most in three perturbed runs is chance, and one that barely moved there can move more on
    another machine.
    """
    noise = {}
    for cell, metrics in reference.items():
        relative = max(
            (
                abs(run.get(cell, {}).get(key, value) - value) / abs(value)
                for run in perturbed
                for key, value in metrics.items()
                if value
            ),
            default=0.0,
        )
        noise[cell] = {key: relative * abs(value) for key, value in metrics.items()}
    return noise


# -- the command ---------------------------------------------------------------------------------
def default_folder(suite: str) -> Path:
    """Where regress runs go: apart from ``bench suite``'s folders, whose cells use native numerics."""
    return cache.cache_root() / "regress" / f"{Path(suite).stem}-quick"


def regress(
    baseline_path: str | Path | None = None, *, update: bool = False, out=None, suite: str = SUITE, log=print
) -> int:
    """Run the regress suite with pinned numerics, compare (or ``update`` the baseline); return the exit code."""
    baseline_path = Path(baseline_path) if baseline_path is not None else DEFAULT_BASELINE
    baseline = _replaceable_baseline(baseline_path) if update else load_baseline(baseline_path)
    from .suite import load

    load(suite)  # a bad suite is refused before anything runs
    if update:  # the baseline is rewritten at the end: check that it can be, before the suite runs
        if baseline_path.is_dir():
            raise ConfigError(f"--baseline {baseline_path} is a folder, not a file")
        outputs.check_location(baseline_path.parent, "--baseline")
    folder = outputs.claim(Path(out) if out else default_folder(suite), outputs.SUITE)
    if update:
        for k in range(len(NOISE_RUNS)):
            outputs.claim(_noise_folder(folder, k), outputs.SUITE)
    log(f"regress: suite {suite}, quick profile, AVX2 kernels, {THREADS} torch thread")
    try:
        reference_numerics, values, timings, dataset_hash = _measure(
            suite, folder, pinned=True, threads=THREADS, force=False
        )
    except RuntimeError as exc:
        log(f"regress: {exc}")
        return 1
    if not numerics.pinned_in_effect(reference_numerics):
        log(
            f"regress: note: the AVX2 pins did not take effect here (torch {reference_numerics['torch_capability']}, "
            f"numpy AVX-512 kernels {reference_numerics['numpy_avx512_kernels']}); the noise tolerance still applies"
        )
    if update:
        return _update(baseline_path, baseline, suite, folder, values, timings, dataset_hash, reference_numerics, log)
    return _report(baseline, values, timings, dataset_hash, reference_numerics, log)


def _noise_folder(folder: Path, k: int) -> Path:
    return folder.parent / f"{folder.name}-noise-{k + 1}"


def _measure(suite: str, folder: Path, *, pinned: bool, threads: int, force: bool):
    """One run of the suite in a process of its own: (numerics, metrics, train seconds, dataset hash)."""
    run_numerics = run_in_child(suite, folder, pinned=pinned, threads=threads, force=force)
    return (run_numerics, *current_metrics(folder))


def _report(baseline, values, timings, dataset_hash, now_numerics, log) -> int:
    made = baseline.get("numerics", {})
    if baseline.get("dataset_hash") and baseline["dataset_hash"] != dataset_hash:
        log(
            f"the data changed, not an estimator: the regress dataset hashes {dataset_hash[:16]}, the baseline's "
            f"{baseline['dataset_hash'][:16]} (simulation code or dataset config changed); every metric below "
            f"compares different data: if the change is meant, rewrite the baseline with `bench regress --update`"
        )
    made_libraries, now_libraries = made.get("libraries", {}), now_numerics.get("libraries", {})
    changed = [
        f"{name} {version} -> {now_libraries.get(name, 'not recorded')}"
        for name, version in made_libraries.items()
        if now_libraries.get(name) != version
    ]
    if changed:
        log(
            f"the libraries changed since the baseline was made: {', '.join(changed)} (a new release can "
            f"round differently; if metrics regressed below, rerun with the baseline's versions to tell)"
        )
    log(f"baseline numerics: {_describe(made)}")
    log(f"these numerics:    {_describe(now_numerics)}")
    old_timings = baseline.get("timings_seconds_not_gated", {})
    log(f"{'cell':<6} {'train s now':>11} {'baseline':>9}")
    for cell, seconds in timings.items():
        before = old_timings.get(cell)
        log(f"{cell:<6} {seconds:>11.2f} {'-' if before is None else f'{before:.2f}':>9}")
    worse = compare(baseline, values)
    n = sum(len(v) for v in baseline["metrics"].values())
    tolerance = baseline["tolerance"]
    if not worse:
        log(
            f"no regression: {n} metrics within tolerance ({tolerance['k']:g} x measured noise, "
            f"at least {tolerance['rel']:g} relative)"
        )
        return 0
    log(f"{len(worse)} of {n} metrics regressed:")
    log(f"{'cell':<6} {'metric':<24} {'baseline':>12} {'now':>12} {'allowed +':>11} {'change':>10}")
    for row in worse:
        now = "missing" if row["now"] is None else f"{row['now']:.6g}"
        log(
            f"{row['cell']:<6} {row['metric']:<24} {row['baseline']:>12.6g} {now:>12} {row['allowed']:>11.3g} "
            f"{row['change']:>10}"
        )
    return 1


def _update(baseline_path, baseline, suite, folder, values, timings, dataset_hash, reference_numerics, log) -> int:
    perturbed, runs = (
        [],
        [{"label": "reference: AVX2 kernels, 1 thread", "numerics": reference_numerics, "train_seconds": timings}],
    )
    for k, (label, pinned, threads) in enumerate(NOISE_RUNS):
        log(f"noise run {k + 1}/{len(NOISE_RUNS)}: {label}")
        noise_folder = _noise_folder(folder, k)
        try:
            run_numerics, run_values, run_timings, run_hash = _measure(
                suite, noise_folder, pinned=pinned, threads=threads, force=True
            )
        except RuntimeError as exc:
            log(f"regress: {exc}")
            return 1
        if run_hash != dataset_hash:
            log(f"regress: noise run {label!r} saw other data ({run_hash[:16]}, not {dataset_hash[:16]})")
            return 1
        perturbed.append(run_values)
        runs.append({"label": label, "numerics": run_numerics, "train_seconds": run_timings})
    noise = measure_noise(values, perturbed)
    old = (baseline or {}).get("metrics", {})
    for cell, metrics in values.items():
        for key, new in metrics.items():
            before = old.get(cell, {}).get(key)
            log(f"  {cell:<6} {key:<24} {before!s:>22} -> {new!r:<22} noise {noise[cell][key]:.3g}")
    document = {
        "suite": suite,
        "profile": "quick",
        "rule": RULE,
        "tolerance": dict(TOLERANCE),
        "dataset_hash": dataset_hash,
        "numerics": reference_numerics,
        "metrics": values,
        "noise": noise,
        "noise_runs": runs,
        "timings_seconds_not_gated": timings,
    }
    baseline_path.parent.mkdir(parents=True, exist_ok=True)
    jsonio.write(baseline_path, document, sort_keys=True)
    log(f"baseline {baseline_path} updated")
    return 0


def _describe(record: dict) -> str:
    if not record:
        return "not recorded"
    return (
        f"{record.get('cpu')}, numpy {record.get('numpy')} (AVX-512 kernels "
        f"{'on' if record.get('numpy_avx512_kernels') else 'off'}), torch {record.get('torch')} "
        f"({record.get('torch_capability')}, {record.get('torch_threads')} thread(s))"
    )


if __name__ == "__main__":
    if len(sys.argv) == 7 and sys.argv[1] == "--child":
        sys.exit(_child(sys.argv[2:]))
    sys.exit("usage: python -m walkbench.harness.regress --child SUITE FOLDER THREADS force|reuse pinned|native")
