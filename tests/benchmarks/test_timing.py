"""The one timing procedure: one thread while timing (restored after), and the conditions kept."""

import torch

from walkbench.estimators.mean import Mean
from walkbench.estimators.mlp import MLP
from walkbench.estimators.stream import call_us
from walkbench.harness.timing import Conditions, conditions, one_thread


def test_one_thread_holds_torch_to_one_and_restores_it():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        with one_thread(Mean()):  # no threads parameter: torch's process-wide count
            assert torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
    estimator = MLP(threads=2)
    with one_thread(estimator):  # its own parameter
        assert estimator.threads == 1
    assert estimator.threads == 2


def test_calls_are_timed_one_at_a_time_after_the_warm_up():
    seen = []
    times = call_us(seen.append, list(range(10)), warmup=3)
    assert seen == list(range(10)) and times.shape == (7,) and (times >= 0).all()


def test_conditions_read_back_and_read_as_one_phrase():
    now = conditions()
    assert now.threads == 1 and now.cores >= 1
    again = Conditions.from_document(now.to_document())
    assert again == now
    assert Conditions(1, 0.5, 2).text() == "one thread, load 0.50 on 2 core(s)"
    assert Conditions(1, None, 2).text() == "one thread, load unknown on 2 core(s)"
    assert Conditions.from_document(None) is None  # a run made before the conditions were kept
