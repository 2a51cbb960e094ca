"""The one atomic-folder writer: whole or nothing; an earlier folder replaced only if walkbench owns it."""

import errno
import os

import pytest

from walkbench.simulation import atomic, outputs
from walkbench.simulation.atomic import atomic_folder
from walkbench.simulation.errors import ConfigError


def _leftovers(parent, name):
    return sorted(p.name for p in parent.iterdir() if p.name != name)


def test_a_folder_appears_whole_and_a_failed_write_leaves_nothing(tmp_path):
    target = tmp_path / "data"
    with atomic_folder(target) as staging:
        (staging / "a.txt").write_text("a")
        assert not target.exists()
    assert (target / "a.txt").read_text() == "a"
    with pytest.raises(RuntimeError), atomic_folder(tmp_path / "other") as staging:
        (staging / "b.txt").write_text("b")
        raise RuntimeError("failed half way")
    assert _leftovers(tmp_path, "data") == []


def test_without_a_kind_a_full_folder_is_never_replaced(tmp_path):
    target = tmp_path / "data"
    target.mkdir()
    (target / "theirs.txt").write_text("keep")
    with pytest.raises(OSError) as info, atomic_folder(target) as staging:
        (staging / "ours.txt").write_text("x")
    assert info.value.errno in (errno.ENOTEMPTY, errno.EEXIST)
    assert sorted(p.name for p in target.iterdir()) == ["theirs.txt"]
    assert _leftovers(tmp_path, "data") == []


def _earlier_run(target):
    target.mkdir()
    (target / "metrics.json").write_text("{}")
    outputs.write_marker(target, outputs.RUN)


def test_an_earlier_run_folder_is_replaced_and_one_not_ours_is_refused(tmp_path):
    target = tmp_path / "run"
    _earlier_run(target)
    with atomic_folder(target, kind=outputs.RUN) as staging:
        (staging / "metrics.json").write_text('{"new": 1}')
    assert (target / "metrics.json").read_text() == '{"new": 1}'
    assert outputs.owned(target, outputs.RUN)  # the marker was written
    assert _leftovers(tmp_path, "run") == []
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError), atomic_folder(foreign, kind=outputs.RUN):
        pytest.fail("the body ran")


def test_the_earlier_run_is_put_back_when_the_rename_fails(tmp_path, monkeypatch):
    target = tmp_path / "run"
    _earlier_run(target)
    real, calls = os.replace, []

    def second_fails(src, dst):
        calls.append(dst)
        if len(calls) == 2:  # the first moves the earlier run aside, the second renames ours
            raise OSError(errno.EIO, "disk gone")
        return real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", second_fails)
    with pytest.raises(OSError, match="disk gone"), atomic_folder(target, kind=outputs.RUN) as staging:
        (staging / "metrics.json").write_text('{"new": 1}')
    assert (target / "metrics.json").read_text() == "{}"
    assert _leftovers(tmp_path, "run") == []


def test_folders_and_files_follow_the_umask_not_0700(tmp_path):
    """Colleagues on a shared machine can read results: a published folder and its files get the
    permissions an ordinary mkdir and open would give them under the umask."""
    import os
    import stat

    from walkbench.simulation import jsonio, outputs
    from walkbench.simulation.atomic import atomic_folder

    before = os.umask(0o022)
    try:
        with atomic_folder(tmp_path / "run", kind=outputs.RUN) as staging:
            jsonio.write(staging / "metrics.json", {"a": 1})
        folder = tmp_path / "run"
        assert stat.S_IMODE(folder.stat().st_mode) == 0o755
        assert stat.S_IMODE((folder / "metrics.json").stat().st_mode) == 0o644
        assert stat.S_IMODE((folder / outputs.MARKER).stat().st_mode) == 0o644
    finally:
        os.umask(before)
