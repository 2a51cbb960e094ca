"""`bench data` and `bench cache` from the command line, bad input included."""

import subprocess
import sys

import pytest

from tests.helpers import bench as _run
from tests.helpers import one_line
from walkbench.simulation import outputs
from walkbench.simulation.errors import ConfigError


def test_generate_then_reuse_then_list_and_clear(capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("WALKBENCH_CACHE", str(tmp_path / "cache"))
    args = ("data", "generate", "--profile", "quick", "--episodes", "3", "--seconds", "2", "--jobs", "1")
    code, out, _ = _run(capsys, *args)
    # 2 s at 30 Hz: 60 samples a walk, one walk a split.
    splits = "train 60 samples / 1 walks, val 60 samples / 1 walks, test 60 samples / 1 walks; falls 0;"
    assert code == 0 and splits in out
    folder = out.splitlines()[0].removeprefix("dataset ")
    assert folder.startswith(str(tmp_path / "cache" / "datasets"))
    code, again, _ = _run(capsys, *args)
    assert code == 0 and again.splitlines()[0] == out.splitlines()[0]
    code, listing, _ = _run(capsys, "cache", "list")
    line = next(line for line in listing.splitlines() if line.split()[0] == "datasets")
    assert code == 0 and line.endswith(f"{folder}  dataset, profile custom, 3 walks of 2.0 s"), line
    code, cleared, _ = _run(capsys, "cache", "clear")
    assert code == 0 and "removed 1" in cleared
    assert not list((tmp_path / "cache" / "datasets").iterdir())


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--profile", "huge"], "unknown profile"),
        (["--episodes", "0"], "episodes"),
        (["--episodes", "-2"], "episodes"),
        (["--seconds", "0"], "seconds"),
        (["--seconds", "-5"], "seconds"),
        (["--stiffness", "3000", "1000"], "stiffness"),
        (["--backend", "spark"], "backend"),
        (["--jobs", "0"], "jobs"),
        (["--episodes", "three"], "invalid int"),
        (["--seed", "-1"], "seed"),
        (["--seed", str(2**32)], "seed"),
        (["--seed", str(2**70)], "seed"),
        (["--stiffness", "nan", "3000"], "stiffness"),
        (["--stiffness", "1000", "inf"], "stiffness"),
        (["--stiffness", "-5", "10"], "stiffness"),
        (["--stiffness", "1000", "1e12"], "stiffness"),
        (["--slope-max", "nan"], "slope-max"),
        (["--slope-max", "inf"], "slope-max"),
        (["--seconds", "1e9"], "seconds must be between"),
        (["--seconds", "nan"], "seconds"),
        (["--seconds", "0.01"], "seconds must be between"),
        (["--episodes", "1000000"], "episodes must be at most"),
        (["--jobs", "100000"], "jobs must be at most"),
        (["--address", "tcp://127.0.0.1:1"], "only used with --backend dask"),
        (["--backend", "dask", "--address", ""], "--address is empty"),
        (["--backend", "dask", "--address", "no-port"], "cannot reach the dask scheduler"),
        (["--controller", "estimated"], "an estimated gait needs the run whose model walks it"),
        (["--controller", "smart"], "unknown dataset controller 'smart'; known: blind, oracle, estimated"),
    ],
)
def test_bad_generate_input_is_one_line_and_exit_2(capsys, argv, needle):
    code, out, err = _run(capsys, "data", "generate", "--out", "/nonexistent/never-written", *argv)
    assert code == 2
    assert needle in err
    assert one_line(err)


def test_a_dataset_walked_by_the_oracle_records_its_controller_and_differs_from_the_blind_one(capsys, tmp_path):
    from walkbench.simulation.dataset import load_manifest, load_split

    common = ("--profile", "quick", "--episodes", "3", "--seconds", "4", "--slope-max", "12", "--jobs", "1")
    folders = {}
    for controller in ("blind", "oracle"):
        out = tmp_path / controller
        code, _, err = _run(capsys, "data", "generate", *common, "--controller", controller, "--out", str(out))
        assert code == 0, err
        folders[controller] = out
    manifests = {c: load_manifest(f) for c, f in folders.items()}
    assert [manifests[c]["config"]["controller"] for c in ("blind", "oracle")] == ["blind", "oracle"]
    assert manifests["blind"]["hash"] != manifests["oracle"]["hash"]
    blind, oracle = (load_split(folders[c], "train") for c in ("blind", "oracle"))
    assert blind["slope"].tolist()[:30] == oracle["slope"].tolist()[:30]  # the same ground ...
    assert not blind["torso_angle"].equals(oracle["torso_angle"])  # ... walked by another gait
    # Its walks replay to the stored samples only when walked by the same gait again.
    figures = tmp_path / "figures"
    code, _, err = _run(capsys, "data", "show", str(folders["oracle"]), "--out", str(figures), "--gif-seconds", "1")
    assert code == 0, err
    assert (figures / "walk.gif").is_file()


def test_a_dead_dask_address_is_one_line_within_seconds(capsys, tmp_path):
    import time

    start = time.perf_counter()
    code, _, err = _run(
        capsys,
        "data",
        "generate",
        "--profile",
        "quick",
        "--episodes",
        "3",
        "--backend",
        "dask",
        "--address",
        "tcp://127.0.0.1:9",
        "--out",
        str(tmp_path / "d"),
    )
    assert code == 2 and "cannot reach the dask scheduler" in err
    assert one_line(err)
    # The old client waited 30 s and then printed a traceback; the connect timeout is 5 s.
    assert time.perf_counter() - start < 25 and not (tmp_path / "d").exists()


def test_jobs_are_capped_by_the_episodes():
    from walkbench.simulation.dataset import make_config, validate_options

    assert validate_options(make_config("quick", episodes=3), 64, "loky", None) == 3


def test_out_that_is_a_file(capsys, tmp_path):
    target = tmp_path / "file.txt"
    target.write_text("not a folder")
    code, _, err = _run(capsys, "data", "generate", "--profile", "quick", "--out", str(target))
    assert code == 2 and "is a file" in err and len(err.strip().splitlines()) == 1


def test_corrupt_cache_from_the_console_script(tmp_path):
    """The installed `bench` script: a truncated cached manifest is one line and exit code 2."""
    env = {"WALKBENCH_CACHE": str(tmp_path / "cache"), "PATH": __import__("os").environ["PATH"]}
    args = [
        sys.executable,
        "-m",
        "walkbench.cli",
        "data",
        "generate",
        "--profile",
        "quick",
        "--episodes",
        "3",
        "--seconds",
        "1",
        "--jobs",
        "1",
    ]
    first = subprocess.run(args, capture_output=True, text=True, env=env)
    assert first.returncode == 0, first.stderr
    manifest = next((tmp_path / "cache" / "datasets").iterdir()) / "manifest.json"
    manifest.write_text(manifest.read_text()[:100])
    second = subprocess.run(args, capture_output=True, text=True, env=env)
    assert second.returncode == 2
    assert "corrupt" in second.stderr and "Traceback" not in second.stderr
    assert len(second.stderr.strip().splitlines()) == 1
    assert second.stdout == ""


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--gif-seconds", "nan"], "gif-seconds"),
        (["--gif-seconds", "-1"], "gif-seconds"),
        (["--gif-seconds", "1e9"], "gif-seconds"),
        (["--split", "nope"], "unknown split"),
    ],
)
def test_bad_show_input_is_one_line_and_exit_2(capsys, tiny_dataset, tmp_path, argv, needle):
    code, _, err = _run(capsys, "data", "show", str(tiny_dataset), "--out", str(tmp_path / "figs"), *argv)
    assert code == 2 and needle in err and one_line(err)
    assert not (tmp_path / "figs").exists()


def test_show_refuses_a_changed_dataset(capsys, tmp_path):
    from walkbench.simulation.dataset import generate, make_config

    folder = generate(make_config("quick", episodes=3, seconds=1.0, seed=4), tmp_path / "d", jobs=1)
    path = folder / "test.parquet"
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0x01
    path.write_bytes(bytes(data))
    code, _, err = _run(capsys, "data", "show", str(folder), "--out", str(tmp_path / "figs"))
    assert code == 2 and "checksum" in err


def test_cache_clear_of_an_unknown_kind_is_refused(capsys):
    code, _, err = _run(capsys, "cache", "clear", "--kind", "../../etc")
    assert code == 2 and "unknown --kind" in err and "known: datasets" in err


def test_show_of_a_missing_folder_is_an_error(capsys, tmp_path):
    code, _, err = _run(capsys, "data", "show", str(tmp_path / "nothing"))
    assert code == 2 and "not a dataset folder" in err


def test_show_draws_features_walker_and_an_animation(capsys, tiny_dataset, tmp_path):
    from PIL import Image

    code, out, err = _run(capsys, "data", "show", str(tiny_dataset), "--out", str(tmp_path), "--gif-seconds", "2")
    assert code == 0, err
    assert {p.name for p in tmp_path.iterdir() if p.name != ".walkbench.json"} == {
        "features.png",
        "walker.png",
        "walk.gif",
    }
    with Image.open(tmp_path / "walker.png") as png:
        assert png.size[0] > 400
    with Image.open(tmp_path / "walk.gif") as gif:
        assert gif.n_frames >= 20  # 2 s at 15 frames a second


def _cmdline(pid: int) -> bytes:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as handle:
            return handle.read()
    except OSError:
        return b""


@pytest.mark.parametrize("signum, code", [("SIGINT", 130), ("SIGTERM", 143), ("a killed worker", 2)])
def test_a_signal_mid_generation_keeps_walks_and_leaves_no_worker(tmp_path, processes, signum, code):
    import os
    import re
    import signal
    import time

    env = {**os.environ, "WALKBENCH_CACHE": str(tmp_path / "cache")}
    episodes = 8  # the signal comes after the first walk is written
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "walkbench.cli",
            "data",
            "generate",
            "--profile",
            "quick",
            "--episodes",
            str(episodes),
            "--seconds",
            "3",
            "--jobs",
            "2",
            "--out",
            str(tmp_path / "d"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        # SIGINT as a terminal delivers it: a shell starts a background job with SIGINT ignored,
        # and Python keeps ignoring it then, so a test run started that way would never see it.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    walks = tmp_path / "cache" / "walks"
    workers, deadline = set(), time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None and not list(walks.glob("*/walk-*.npz")):
            workers |= processes.descendants(proc.pid)
            time.sleep(0.05)
        workers |= processes.descendants(proc.pid)
        if signum == "a killed worker":
            loky = [p for p in sorted(workers) if processes.alive(p) and b"LokyProcess" in _cmdline(p)]
            assert loky, f"no live loky worker among {sorted(workers)}"
            os.kill(loky[0], signal.SIGKILL)
        else:
            proc.send_signal(getattr(signal, signum))
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:  # a failed check above must not leave the command running
            proc.kill()
            proc.communicate()
    assert proc.returncode == code, err
    # bench's last line says what was kept. loky's resource tracker, a process of its own that
    # outlives the command by a moment, may warn after it about a leaked semaphore of the killed
    # workers it could not unlink: those warnings, and only those, may follow. A Python warning is
    # a "file:line: Category: message" line and then the indented source line that raised it.
    lines = err.strip().splitlines()
    ours = max(i for i, line in enumerate(lines) if line.startswith("bench: "))
    last, after = lines[ours], lines[ours + 1 :]
    assert not after or not after[0][:1].isspace(), err
    assert all("resource_tracker" in line for line in after if not line[:1].isspace()), err
    assert "walks are kept" in last and "run the same command again to resume" in last
    assert "Traceback" not in err, err
    kept = int(re.search(rf"(\d+) of {episodes} walks are kept", last).group(1))
    assert 1 <= kept < episodes and len(list(walks.glob("*/walk-*.npz"))) == kept
    assert not (tmp_path / "d").exists()
    assert len(workers) >= 2  # the two loky workers (and loky's resource tracker) were seen
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(processes.alive(p) for p in workers):
        time.sleep(0.1)
    assert not [p for p in workers if processes.alive(p)], "worker processes outlived the command"


@pytest.mark.parametrize("where", ["someone's figures", "/proc/walkbench-test", "under-a-file"])
def test_show_never_overwrites_figures_it_did_not_write(capsys, tiny_dataset, tmp_path, where):
    (tmp_path / "features.png").write_bytes(b"someone's picture")
    (tmp_path / "file").write_text("x")
    out = {"someone's figures": tmp_path, "under-a-file": tmp_path / "file" / "figures"}.get(where, where)
    code, _, err = _run(capsys, "data", "show", str(tiny_dataset), "--out", str(out))
    assert code == 2 and "--out" in err and len(err.strip().splitlines()) == 1, err
    assert (tmp_path / "features.png").read_bytes() == b"someone's picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["features.png", "file"]


def test_generate_with_stderr_in_a_file_prints_progress_lines(tmp_path):
    log = tmp_path / "stderr.log"
    with log.open("w") as stderr:
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "walkbench.cli",
                "data",
                "generate",
                "--profile",
                "quick",
                "--episodes",
                "3",
                "--seconds",
                "2",
                "--jobs",
                "1",
                "--out",
                str(tmp_path / "d"),
            ],
            stdout=subprocess.PIPE,
            stderr=stderr,
            text=True,
            timeout=300,
        )
    assert result.returncode == 0
    lines = [line for line in log.read_text().splitlines() if line.startswith("walks ")]  # not a stray warning
    assert [line.split(",")[0] for line in lines] == ["walks 1/3 (33 %)", "walks 2/3 (67 %)", "walks 3/3 (100 %)"]


@pytest.mark.parametrize("case", ["unmarked", "link", "link-inside"])
def test_show_never_draws_over_or_through_what_is_not_walkbench_s(tiny_dataset, tmp_path, case):
    """``DIR/figures`` without a record of what walkbench drew there (a user's ``walk.gif``, or an
    older walkbench's pictures: nothing tells them apart), a ``figures`` link to a user's folder, or
    a link inside it: refused before anything is drawn, the user's files as they were."""
    import shutil

    from walkbench.simulation import show

    figures = tiny_dataset / "figures"
    shutil.rmtree(figures, ignore_errors=True)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "walk.gif").write_bytes(b"the user's animation")
    if case == "unmarked":
        figures.mkdir()
        (figures / "walk.gif").write_bytes(b"the user's animation")
        watched = figures / "walk.gif"
    elif case == "link":
        figures.symlink_to(mine, target_is_directory=True)
        watched = mine / "walk.gif"
    else:
        figures.mkdir()
        outputs.write_marker(figures, outputs.FIGURES)
        (figures / "walk.gif").symlink_to(mine / "walk.gif")
        watched = mine / "walk.gif"
    try:
        with pytest.raises(ConfigError, match="figures"):
            show.show(tiny_dataset)
        assert watched.read_bytes() == b"the user's animation" and sorted(p.name for p in mine.iterdir()) == [
            "walk.gif"
        ]
    finally:
        if figures.is_symlink():
            figures.unlink()
        else:
            shutil.rmtree(figures)


def test_cache_clear_removes_only_what_walkbench_wrote_and_never_follows_a_link(capsys, monkeypatch, tmp_path):
    cache = tmp_path / "cache"
    monkeypatch.setenv("WALKBENCH_CACHE", str(cache))
    assert (
        _run(capsys, "data", "generate", "--profile", "quick", "--episodes", "3", "--seconds", "1", "--jobs", "1")[0]
        == 0
    )
    victim = tmp_path / "victim"
    (victim / "sub").mkdir(parents=True)
    (victim / "sub" / "v.txt").write_text("mine")
    (cache / "suites").symlink_to(victim)  # a kind folder that is a link
    (cache / "runs" / "mine").mkdir(parents=True)
    (cache / "runs" / "mine" / "x.txt").write_text("mine too")  # a folder walkbench did not write
    (cache / "datasets" / "link").symlink_to(victim / "sub")  # an entry that is a link
    code, out, _ = _run(capsys, "cache", "clear")
    assert code == 0 and "removed 1 cached folder" in out and "left 3 folder(s)" in out
    assert (victim / "sub" / "v.txt").read_text() == "mine"
    assert (cache / "runs" / "mine" / "x.txt").read_text() == "mine too"
    assert [p.name for p in (cache / "datasets").iterdir()] == ["link"]
