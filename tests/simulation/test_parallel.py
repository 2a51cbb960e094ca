"""The one parallel map: in process in order, on loky workers unordered, and stopped when left early."""

import os

import pytest

from walkbench.simulation.errors import ConfigError
from walkbench.simulation.parallel import fan_out


def _square_and_pid(x):
    return x * x, os.getpid()


def test_one_job_runs_here_in_order():
    results = list(fan_out(_square_and_pid, [(k,) for k in range(5)], jobs=1))
    assert [r[0] for r in results] == [0, 1, 4, 9, 16]
    assert {r[1] for r in results} == {os.getpid()}


def test_loky_workers_give_every_result_once():
    results = list(fan_out(_square_and_pid, [(k,) for k in range(6)], jobs=2, backend="loky"))
    assert sorted(r[0] for r in results) == [0, 1, 4, 9, 16, 25]
    assert os.getpid() not in {r[1] for r in results}


def test_a_finished_loky_map_leaves_no_worker_alive():
    """Its workers are killed when it ends, not left idle for loky to stop politely at exit: an idle
    worker that died holding the lock of loky's task queue made that stop wait forever."""
    import time

    results = list(fan_out(_square_and_pid, [(k,) for k in range(6)], jobs=2, backend="loky"))
    workers = {r[1] for r in results}
    assert workers and os.getpid() not in workers
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(pid) for pid in workers)
    # The next map starts workers of its own.
    assert sorted(r[0] for r in fan_out(_square_and_pid, [(k,) for k in range(3)], jobs=2)) == [0, 1, 4]


def test_a_map_left_early_runs_nothing_more():
    calls = []

    def record(x):
        calls.append(x)
        return x

    results = fan_out(record, [(k,) for k in range(5)], jobs=1)
    assert next(results) == 0
    results.close()
    assert calls == [0]


def test_no_items_start_no_workers_and_an_unknown_backend_is_refused():
    assert list(fan_out(_square_and_pid, [], jobs=4, backend="dask")) == []
    with pytest.raises(ConfigError, match="unknown backend"):
        list(fan_out(_square_and_pid, [(1,)], jobs=2, backend="threads"))


_KILLED_MAP = """
import os, sys, time
sys.path.insert(0, {root!r})
from tests.simulation.test_parallel import _write_pid_and_wait
from walkbench.simulation.parallel import fan_out
for _ in fan_out(_write_pid_and_wait, [({folder!r}, k) for k in range(2)], jobs=2, backend="loky"):
    pass
"""


def _write_pid_and_wait(folder, k):
    """A task that would run for a minute: it says which process runs it, then sleeps."""
    import time
    from pathlib import Path

    Path(folder, f"{k}.pid").write_text(str(os.getpid()))
    time.sleep(60)
    return k


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped) counts as gone
    stat = f"/proc/{pid}/stat"
    return not (os.path.exists(stat) and open(stat).read().split(") ")[-1].startswith("Z"))


def test_loky_workers_exit_soon_after_the_command_is_killed(tmp_path):
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[2])
    script = _KILLED_MAP.format(root=root, folder=str(tmp_path))
    command = subprocess.Popen([sys.executable, "-c", script])
    deadline = time.monotonic() + 60
    while sum(bool(p.read_text()) for p in tmp_path.glob("*.pid")) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    workers = [int(p.read_text()) for p in tmp_path.glob("*.pid")]
    assert len(workers) == 2 and all(_alive(pid) for pid in workers)
    command.send_signal(signal.SIGKILL)
    command.wait()
    deadline = time.monotonic() + 10  # a worker checks twice a second; far less than its 60 s task
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(pid) for pid in workers)
