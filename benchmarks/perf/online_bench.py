"""What online use of a saved run looks like on a dataset: every mode's latency, error sigma,
detection delays and sigma against the time since a boundary, measured by this checkout's code.

    python benchmarks/perf/online_bench.py RUN_FOLDER [RUN_FOLDER ...] --data DATASET

For each run: its model on the dataset's test walks (selected and z-scored as the run was, with
its label source), measured as ``bench run`` measures ``online`` (``online_measure.measure``), and
the test windows' sigma split by whether the label was seen. Prints a block per run and the CPU.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from walkbench.harness import online_measure
from walkbench.harness.data import load_dataset
from walkbench.harness.estimator_params import resolve_estimator
from walkbench.harness.run_folder import load_model, read_document
from walkbench.harness.runner import TEST_WINDOWS, _test_metrics


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def report(run_folder: Path, data: Path) -> None:
    document = read_document(run_folder)
    spec, scaling = document["spec"], document["scaling"]
    label_source = spec.get("label", "hip")
    estimator = load_model(resolve_estimator(document["estimator"]["name"]), run_folder / "model")
    selection = {
        "window": spec["window"],
        "features": spec["features"],
        "targets": spec["targets"],
        "label_source": label_source,
    }
    test = load_dataset(data, **selection, stats=scaling).splits.test
    result = online_measure.measure(estimator, test, label_source)
    print(f"{run_folder}: {document['estimator']['name']}, window {spec['window']}, label {label_source}")
    windows = test.evenly_spaced(TEST_WINDOWS)
    measured = _test_metrics(np.asarray(estimator.predict(windows.X), np.float64), windows, label_source)
    for target, values in measured.items():
        print(
            f"  test windows {target:<11} sigma {values['std']:.4f}, seen {values['std_seen']:.4f}, "
            f"unseen {values['std_unseen']:.4f}, share unseen {values['share_unseen']:.4f}"
        )
    edges = np.asarray(online_measure.online.SINCE_BOUNDARY_EDGES_S)
    for mode in result.modes:
        m = result.by_mode[mode]
        print(f"  mode {mode}: latency p50 {m.latency_us['p50']:.1f} us, p99 {m.latency_us['p99']:.1f} us")
        for target in test.target_names:
            d = m.detection_delay_s[target]
            by_time = np.asarray(m.std_by_time_since_boundary[target], np.float64)
            first = np.nanmean(by_time[edges[1:] <= 0.5])
            late = np.nanmean(by_time[edges[:-1] >= 1.0])
            print(
                f"    {target:<11} sigma {m.std[target]:.4f}; delay median {d['median']:.3f} s, p90 {d['p90']:.3f} s, "
                f"{d['censored']} censored of {d['n_boundaries']} ({d['n_left_out']} left out); "
                f"sigma in the first 0.5 s after a boundary {first:.3f}, 1-2 s after {late:.3f}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders written by bench run")
    parser.add_argument("--data", required=True, help="the dataset folder whose test walks to stream")
    args = parser.parse_args()
    print(f"CPU: {cpu_model()}")
    for run in args.runs:
        report(Path(run), Path(args.data))


if __name__ == "__main__":
    main()
