"""One vocabulary: ``std`` is the error's spread, the predictive σ is ``sigma`` everywhere (old names
still read), and the retired spellings are gone from the package's source."""

import os
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import walkbench
from walkbench.estimators.stream import Estimate
from walkbench.harness import suite_files

#: Spellings the predictive σ, the label source and the networks' input shape had before walkbench 0.2.
RETIRED = {
    "a predictive-σ column named _std": re.compile(r"\{(target|name|t)\}_std\b"),
    "Estimate.std read in walkbench's own code": re.compile(r"\bestimate\.std\b"),
    "the networks' shape_": re.compile(r"\bself\.shape_\b"),
    "the label source read as .label (it is label_source)": re.compile(r"\b(spec|row|r|opened)\.label\b(?![( `])"),
    "the label source passed as label=": re.compile(r"\bload_(splits|dataset)\([^)]*\blabel=(?!\.\.\.)"),
    "a walk called an episode in code": re.compile(r"(?<![`\"'])\bepisode\b(?![`\"'])|\brun_episode\b|\.episode\b"),
    "the predictive σ held as .std": re.compile(r"\b(chosen|result|tested|trained)\.std\b"),
}


def test_the_package_source_has_none_of_the_retired_spellings():
    root = Path(walkbench.__file__).parent
    # os.walk follows the package's links into simulation/, estimators/ and benchmarks/ (rglob does not).
    paths = sorted(Path(folder, name) for folder, _, names in os.walk(root, followlinks=True) for name in names)
    found = []
    scanned = {p.relative_to(root).parts[0] for p in paths}
    assert {"simulation", "estimators", "harness", "report", "cli.py"} <= scanned
    for path in paths:
        if path.suffix != ".py" or "_aliases" in path.parts:
            continue
        text = path.read_text()
        if path.name == "vocabulary.py":  # it names each retired spelling once, to say where it still stands
            continue
        found += [f"{path.relative_to(root)}: {what}" for what, pattern in RETIRED.items() if pattern.search(text)]
    assert not found


def test_an_estimate_names_its_sigma_and_the_old_name_warns():
    estimate = Estimate(np.zeros(2), np.ones(2))
    assert estimate.sigma is estimate[1]
    with pytest.warns(DeprecationWarning, match="Estimate.sigma"):
        assert estimate.std is estimate.sigma
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert estimate.sigma is not None  # the new name never warns


def test_a_run_written_before_the_rename_reads_its_sigma_columns_as_sigma(tmp_path):
    run = tmp_path / "suite" / "cells" / "k" / "run"
    run.mkdir(parents=True)
    (run / "metrics.json").write_text('{"n_test": 2}')
    old = pd.DataFrame({"slope_pred": [0.1, 0.2], "slope_std": [0.3, 0.4], "slope_std_phys": [0.7, 0.9]})
    old.to_parquet(run / "predictions.parquet", index=False)
    loaded = suite_files.read_cell_run(tmp_path / "suite", {"name": "c", "key": "k"})["predictions"]
    assert list(loaded.columns) == ["slope_pred", "slope_sigma", "slope_sigma_phys"]
