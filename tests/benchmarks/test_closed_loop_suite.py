"""A suite's closed loop: grounds walked blind, by the oracle and by each finished cell's model,
trained on the suite's dataset, on one walked by the adapted gait, or on a DAgger round's (walks by
a finished cell's own estimate joined to its training data); cached and resumable."""

import json
from pathlib import Path

import pandas as pd
import pytest

from walkbench.harness import suite_runner
from walkbench.harness.closed_loop import COLUMNS
from walkbench.harness.loop_runner import LOOP_TABLE, LOOPS_DIR
from walkbench.harness.suite import load
from walkbench.simulation.errors import ConfigError

LOOP_SUITE = """
window = 5
trials = 1
epochs = 1
[cells.mlp]
estimator = "mlp"
[cells.mlp_adapted]
estimator = "mlp"
dataset = "adapted"
[datasets.adapted]
controller = "oracle"
slope_max = 12.0
episodes = 5
seconds = 8.0
[cells.mlp_dagger]
estimator = "mlp"
dataset = "round"
[datasets.round]
walked_by = "mlp_adapted"
[grounds.steep]
slope_max = 15.0
[loop]
walks = 2
seconds = 4.0
seed = 41
"""


@pytest.fixture(scope="module")
def loop_suite(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("loop")
    path = tmp / "loop.toml"
    path.write_text(LOOP_SUITE)
    logged = []
    folder = suite_runner.run_suite(str(path), profile="quick", out=tmp / "out", jobs=2, log=logged.append)
    return path, folder, logged


def test_every_walker_walks_the_same_walks_of_every_ground(loop_suite):
    _, folder, logged = loop_suite
    table = pd.read_parquet(folder / LOOP_TABLE)
    assert list(table.columns) == COLUMNS
    walkers = table.groupby(["controller", "estimator", "training"], sort=False).size().to_dict()
    assert walkers == {
        ("blind", "", ""): 2,
        ("oracle", "", ""): 2,
        ("estimated", "mlp", "blind_gait"): 2,
        ("estimated", "mlp", "adapted"): 2,
        ("estimated", "mlp", "dagger"): 2,
    }
    assert set(table["terrain"]) == {"steep"} and set(table["slope_max"]) == {15.0}
    assert all(sorted(g["walk"]) == [0, 1] for _, g in table.groupby(["controller", "estimator", "training"]))
    assert set(table["seed"]) == {41}
    blind, oracle = (table[table["controller"] == c].set_index("walk") for c in ("blind", "oracle"))
    assert blind.loc[0, "fell"] and not oracle.loc[0, "fell"]  # walk 0 of seed 41: see test_closed_loop
    estimated = table[table["controller"] == "estimated"]
    assert (estimated["update_p50_us"] > 0).all()
    assert any("closed loop: 1 ground(s) x 5 walker(s): 5 walked, 0 reused" in line for line in logged)


def test_a_cell_on_a_suite_dataset_trains_on_the_adapted_gait_s_walks(loop_suite):
    _, folder, _ = loop_suite
    cells = json.loads((folder / "suite.json").read_text())["cells"]
    keys = {c["name"]: c["key"] for c in cells}
    assert keys["mlp"] != keys["mlp_adapted"]
    spec = json.loads((folder / "cells" / keys["mlp_adapted"] / "run" / "metrics.json").read_text())["spec"]
    manifest = json.loads((Path(spec["dataset"]) / "manifest.json").read_text())
    assert manifest["config"]["controller"] == "oracle" and manifest["config"]["sim"]["terrain"]["slope_max"] == 12.0
    assert (manifest["config"]["episodes"], manifest["config"]["seconds"]) == (5, 8.0)  # the table's size


def test_a_dagger_round_walks_by_its_walker_s_model_and_joins_its_training_data(loop_suite):
    from walkbench.harness.model_gait import model_digest
    from walkbench.simulation.dataset import load_split

    _, folder, logged = loop_suite
    cells = {c["name"]: c for c in json.loads((folder / "suite.json").read_text())["cells"]}
    assert cells["mlp_dagger"]["status"] == "ok" and cells["mlp_dagger"]["dataset"] == "round"
    spec = json.loads((folder / "cells" / cells["mlp_dagger"]["key"] / "run" / "metrics.json").read_text())["spec"]
    joined = json.loads((Path(spec["dataset"]) / "manifest.json").read_text())
    walker_run = folder / "cells" / cells["mlp_adapted"]["key"] / "run"
    walker_data = Path(json.loads((walker_run / "metrics.json").read_text())["spec"]["dataset"])
    base = json.loads((walker_data / "manifest.json").read_text())
    assert joined["aggregate"]["base"]["hash"] == base["hash"]
    assert joined["aggregate"]["added"]["gait"]["model"] == model_digest(walker_run)
    assert joined["config"]["sim"] == base["config"]["sim"]  # the walker's ground: ±12°
    assert joined["splits"]["test"] == base["splits"]["test"] and joined["splits"]["val"] == base["splits"]["val"]
    assert joined["aggregate"]["added"]["seed"] == 1 != base["seed"]  # new ground, not the base's val and test
    added = len(load_split(Path(spec["dataset"]), "train")) - len(load_split(walker_data, "train"))
    assert added > 0 and added == sum(w["samples"] for w in joined["walks"][len(base["walks"]) :])
    assert any("1 more after a DAgger round" in line for line in logged)


def test_a_dagger_round_whose_walker_did_not_finish_skips_its_cells(tmp_path):
    path = tmp_path / "s.toml"  # the TCN declines a window of 5 samples: its cell is skipped
    path.write_text(
        'window = 5\ntrials = 1\n[cells.declined]\nestimator = "tcn"\n'
        '[cells.after]\nestimator = "mean"\ndataset = "round"\n[datasets.round]\nwalked_by = "declined"\n'
    )
    logged = []
    folder = suite_runner.run_suite(str(path), profile="quick", out=tmp_path / "out", log=logged.append)
    cells = {c["name"]: c for c in json.loads((folder / "suite.json").read_text())["cells"]}
    assert cells["declined"]["status"] == "skipped"
    assert cells["after"]["status"] == "skipped"
    assert cells["after"]["reason"] == "its DAgger round's walker, cell declined, did not finish"
    assert any("DAgger round: 0 cell(s), 0 cached, 0 to run; 1 skipped" in line for line in logged)
    from walkbench.report.report import write_report

    md, _ = write_report(folder)  # a suite with a skipped round still has its report
    assert "| skipped: its DAgger round's walker, cell declined, did not finish |" in md.read_text()


def test_a_rerun_reuses_the_walks_and_walks_again_a_unit_whose_table_is_gone(loop_suite):
    path, folder, _ = loop_suite
    before = pd.read_parquet(folder / LOOP_TABLE)
    logged = []
    suite_runner.run_suite(str(path), profile="quick", out=folder, jobs=2, log=logged.append)
    assert any("0 walked, 5 reused" in line for line in logged)
    assert any("DAgger round: 1 cell(s), 1 cached, 0 to run; 0 skipped" in line for line in logged)
    pd.testing.assert_frame_equal(pd.read_parquet(folder / LOOP_TABLE), before)
    unit = sorted((folder / LOOPS_DIR).glob("*.parquet"))[0]
    unit.unlink()  # (a table changed by hand would be the user's: the suite would refuse to start)
    logged.clear()
    suite_runner.run_suite(str(path), profile="quick", out=folder, jobs=2, log=logged.append)
    assert any("1 walked, 4 reused" in line for line in logged)
    pd.testing.assert_frame_equal(pd.read_parquet(folder / LOOP_TABLE), before)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("[grounds.g]\nslope_max = 50.0\n", "grounds.g.slope_max = 50.0: expected degrees in [0, 45)"),
        ("[grounds.g]\nslope = 5.0\n", "grounds.g: unknown key 'slope'"),
        ("[loop]\nwalks = 0\n", "loop.walks = 0: expected a whole number"),
        ("[loop]\ndelay = -1\n", "loop.delay = -1: expected seconds in [0, 10]"),
        (
            '[datasets.d]\ncontroller = "estimated"\n',
            "datasets.d.controller = 'estimated': expected one of blind, oracle (a model's gait: walked_by = CELL)",
        ),
        ("[datasets.blind_gait]\n", "blind_gait names the training of other cells"),
        ("[datasets.dagger]\n", "dagger names the training of other cells"),
        ('[datasets.d]\nwalked_by = "nobody"\n', "datasets.d.walked_by = 'nobody': no such cell"),
        ('[datasets.d]\nwalked_by = ""\n', "datasets.d.walked_by = '': expected the name of one of the suite's cells"),
        ('[datasets.d]\nwalked_by = "c"\nslope_max = 9.0\n[cells.c]\n', "datasets.d.slope_max: a dataset walked_by"),
        ('[datasets.d]\nwalked_by = "c"\nseed = -1\n[cells.c]\n', "datasets.d.seed = -1: expected a whole number"),
        ('[datasets.d]\nwalked_by = "c"\nseed = 0\n[cells.c]\n', "datasets.d.seed = 0: expected a whole number in [1"),
        (
            '[datasets.d]\nwalked_by = "c"\n[datasets.e]\nwalked_by = "c"\n[cells.c]\n'
            '[cells.f]\ndataset = "d"\n[cells.g]\ndataset = "e"\n',
            "cells f and g both train mean on a DAgger round",
        ),
        ("[datasets.d]\nseed = 3\n", "datasets.d.seed: a training dataset walks the profile's seed"),
        ('[datasets.d]\nepisodes = "many"\n', "datasets.d.episodes = 'many': expected a whole number of walks"),
        ("[datasets.d]\nseconds = true\n", "datasets.d.seconds = True: expected seconds a walk"),
        ('[datasets.d]\nwalked_by = "c"\nepisodes = 9\n[cells.c]\n', "datasets.d.episodes: a dataset walked_by"),
        (
            '[datasets.d]\nwalked_by = "c"\n[datasets.e]\nwalked_by = "f"\n[cells.c]\n[cells.f]\ndataset = "d"\n',
            "datasets.e.walked_by = 'f': that cell trains on a DAgger round itself",
        ),
        ('[cells.c]\ndataset = "nope"\n', "cells.c.dataset = 'nope': expected one of the suite's datasets"),
        ("[loop]\nseed = 0\n", "loop.seed = 0: the profiles' datasets walk that seed"),
        (
            '[datasets.d]\nwalked_by = "c"\nseed = 7\n[cells.c]\n[loop]\nseed = 7\n',
            "loop.seed = 7: datasets.d walks that seed",
        ),
        ('[datasets.d]\nwalked_by = "c"\n[cells.c]\n[loop]\nseed = 1\n', "loop.seed = 1: datasets.d walks that seed"),
    ],
)
def test_bad_closed_loop_tables_name_the_file_and_key(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(f'estimator = "mean"\n{text}')
    with pytest.raises(ConfigError) as info:
        load(str(path))
    assert needle in str(info.value) and str(path) in str(info.value)


def test_a_training_dataset_no_walk_can_be_made_of_is_refused_before_any_work(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('estimator = "mean"\n[cells.c]\ndataset = "d"\n[datasets.d]\nepisodes = 2\n')
    with pytest.raises(ConfigError, match=r"s.toml: datasets.d: episodes must be at least 3"):
        suite_runner.run_suite(str(path), profile="quick", out=tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_the_shipped_closed_loop_suite_walks_every_streaming_estimator_on_four_grounds():
    suite = load("closed-loop")
    assert [g.name for g in suite.grounds] == ["slope_12", "slope_15", "slope_20", "soft_12"]
    assert suite.loop.walks >= 50 and suite.loop.seconds >= 60.0 and suite.loop.seed not in (0, 31, 32, 41)
    trained = {(c.spec.estimator, c.dataset) for c in suite.cells}
    assert {e for e, d in trained if d == ""} == {e for e, d in trained if d == "adapted_gait"}
    assert suite.datasets["adapted_gait"].controller == "oracle"
    rounds = {c.name: suite.datasets[c.dataset].walked_by for c in suite.cells if c.dataset.endswith("_round")}
    assert rounds == {
        "lstm_dagger": "adapted_gait[estimator=lstm]",
        "gru_dagger": "adapted_gait[estimator=gru]",
        "lstm_tuned_dagger": "lstm_tuned_adapted_gait",
    }


def test_the_report_ranks_the_estimators_by_the_falls_they_prevent(loop_suite):
    from walkbench.report.closed_loop import ranking, read
    from walkbench.report.report import write_report

    _, folder, _ = loop_suite
    md, html = write_report(folder)
    text = md.read_text()
    assert "## Closed loop: the estimators ranked by the falls they prevent" in text
    assert "steep: the oracle fell 0/2 where blind fell" in text  # walk 0 of seed 41 falls blind
    for name in ("closed_loop_falls.png", "closed_loop_speed.png"):
        assert (folder / "figures" / name).stat().st_size > 5000
    loop = read(folder)
    blind = loop.stats[(("blind", "", ""), "steep")]
    assert blind.falls >= 1 and blind.rate_ci[0] < blind.rate < blind.rate_ci[1] or blind.falls == blind.walks
    ranked = ranking(loop, [], {})
    assert {r.walker for r in ranked} == {
        ("estimated", "mlp", "blind_gait"),
        ("estimated", "mlp", "adapted"),
        ("estimated", "mlp", "dagger"),
    }
    for r in ranked:  # paired: blind's falls less its own on the same walks
        own = loop.stats[(r.walker, "steep")].falls
        assert r.prevented == {"steep": blind.falls - own} and r.falls == own
    dagger, adapted = (loop.stats[(("estimated", "mlp", t), "steep")].falls for t in ("dagger", "adapted"))
    assert f"One DAgger round: mlp fell {dagger} times on every ground together after it, against " in text
    assert f"{adapted} (adapted)" in text
    assert "Closed loop" in html.read_text()
