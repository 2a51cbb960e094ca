"""The report's calibration table, its findings and the reliability diagrams, from rows made here."""

from PIL import Image

from walkbench.harness.metrics import COVERAGE_LEVELS, nominal
from walkbench.report import calibration, fig_reliability
from walkbench.report.aggregate import CellRow, TargetErrors


def _sigma(coverage_95, coverage_68=0.70, nll=0.1):
    """Sigma metrics whose curve passes through the two levels given (the rest nominal)."""
    out = {f"coverage_{p}": nominal(p) for p in COVERAGE_LEVELS}
    out.update(coverage_95=coverage_95, coverage_68=coverage_68, nll=nll, z_std=1.0)
    return out


def _row(estimator, sigma, std=0.2):
    errors = {
        t: TargetErrors(mean=0.0, std=std, std_ci=(std, std), sigma=dict(sigma.get(t, {})))
        for t in ("slope", "compliance")
    }
    return CellRow(
        cell=f"{estimator}@30",
        status="ok",
        estimator=estimator,
        window=30,
        width=128,
        features="all",
        targets="both",
        val_min=0.1,
        val_trials=(0.1,),
        errors=errors,
    )


ROWS = [
    _row("lstm", {"slope": _sigma(0.95, 0.85, nll=-0.3), "compliance": _sigma(0.96, 0.80, nll=-0.2)}, std=0.15),
    _row("svm", {"slope": _sigma(0.91, nll=0.4), "compliance": _sigma(0.95, nll=0.3)}, std=0.3),
    _row("plugin", {}, std=0.25),  # no sigma
]


def test_the_table_lists_every_ranked_entry_and_marks_one_without_a_sigma():
    title, (header, body) = calibration.calibration_table(ROWS)
    assert title == "Calibration of the predictive σ at window 30"
    assert header[:3] == ["estimator", "slope cover 68 %", "slope cover 95 %"]
    assert [line[0] for line in body] == ["lstm", "plugin", "svm"]  # rank order (mean σ)
    assert body[0][1:5] == ["0.850", "0.950", "-0.300", "1.00"]
    assert body[1][1] == "no σ"


def test_no_table_when_nothing_has_a_sigma():
    assert calibration.calibration_table([_row("plugin", {})]) is None
    assert calibration.findings([_row("plugin", {})]) == []


def test_the_findings_name_who_leaves_the_95_band_whose_tails_are_heavy_and_the_best_nll():
    found = calibration.findings(ROWS)
    assert found[0].startswith("The 95 % interval covers 0.93–0.97 of the test truths for 1 of 2 estimators")
    assert "outside the band: svm slope 0.910" in found[0]
    assert any("heavier tails" in f and "lstm (slope 0.85, compliance 0.80)" in f and "svm" not in f for f in found)
    assert any(f.startswith("Best slope NLL: lstm (-0.300") and "svm, 0.400" in f for f in found)
    assert found[-1] == "No predictive σ, so not scored here: plugin."


def test_all_inside_the_band_says_so_with_the_range():
    rows = [
        _row("lstm", {"slope": _sigma(0.95), "compliance": _sigma(0.94)}),
        _row("gru", {"slope": _sigma(0.96), "compliance": _sigma(0.95)}),
    ]
    assert calibration.findings(rows)[0] == (
        "The 95 % interval covers 0.940–0.960 of the test truths: within 0.93–0.97 for all 2 estimators "
        "with a σ at window 30, on both targets."
    )


def test_the_reliability_figure_has_a_panel_per_entry(tmp_path):
    rows = [r for r in ROWS if calibration.has_sigma(r)]
    path = fig_reliability.reliability_figure(tmp_path / "reliability.png", [(r.estimator, r) for r in rows], 30)
    with Image.open(path) as image:
        width, height = image.size
    assert width > height  # two panels side by side
    x, y = fig_reliability.curve(rows[1], "slope")
    assert len(x) == len(COVERAGE_LEVELS) and y[list(x).index(0.95)] == 0.91
