"""The one parallel map: in process in order, on loky workers unordered, and stopped when left early."""

import os

import pytest

from simulation.errors import ConfigError
from simulation.parallel import fan_out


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
