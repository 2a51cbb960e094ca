"""Training the trials of a cell together as one batched model, against one trial after another.

    python benchmarks/perf/batched_trials.py [--trials 3] [--threads 1 2] [--repeats 5] [--batches 30]

Each form trains ``trials`` copies of the thesis's recurrent core (2 x LSTM 128 with dropout
between the layers) under one linear head, with RMSprop, on batches of 32 windows of 30 samples and
45 features, every trial on batches of its own, as the thesis's protocol has it. (The estimator's
own heads, a 128-unit ReLU layer a target, and its input dropout add roughly a sixth to a step;
they would add it to every form alike.) It prints the milliseconds a training step costs each trial
(forward, backward, optimiser step), min and median over the repeats, and each form's speed-up over
``sequential``:

- ``sequential``: one ``nn.LSTM`` a trial, the trials stepped in turn (``bench run`` trains one
  trial after the other with the same eager step).
- ``block``: one ``nn.LSTM`` ``trials`` times as wide whose weights are block-diagonal (each
  trial's block reads only its own features; the gradient of the blocks off the diagonal is zeroed
  before each step, so the trials stay independent; the blocks start from the wide LSTM's own
  initial scale, which does not change the cost). One fused call for all trials, at the price of
  ``trials``^2 times the recurrent multiply-adds of one trial.
- ``bmm``: the LSTM written out with stacked weights, one batched matrix product a gate step for all
  trials (the same multiply-adds as ``sequential``, without the fused recurrent kernel).
- ``vmap``: ``torch.func.vmap`` of each trial's gradient over the trials' stacked parameters with
  ``functional_call`` (without the dropout between the layers: vmap has no rule for the LSTM that
  has it; for the one without, torch falls back to a loop over the trials, and says so).

The data are random: the cost of a step does not depend on the values.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
import warnings

import torch
from torch import nn

BATCH, WINDOW, FEATURES, WIDTH, TARGETS = 32, 30, 45, 128, 2


def _rmsprop(params) -> torch.optim.Optimizer:
    return torch.optim.RMSprop(params, lr=1e-3, alpha=0.9, eps=1e-7)


class Sequential:
    def __init__(self, trials: int):
        self.nets = [nn.LSTM(FEATURES, WIDTH, num_layers=2, batch_first=True, dropout=0.2) for _ in range(trials)]
        self.heads = [nn.Linear(WIDTH, TARGETS) for _ in range(trials)]
        self.optimizers = [_rmsprop([*n.parameters(), *h.parameters()]) for n, h in zip(self.nets, self.heads)]

    def step(self, x: torch.Tensor, y: torch.Tensor) -> None:
        for k, (net, head, optimizer) in enumerate(zip(self.nets, self.heads, self.optimizers)):
            optimizer.zero_grad(set_to_none=True)
            loss = ((head(net(x[k])[0]) - y[k]) ** 2).mean()
            loss.backward()
            optimizer.step()


class Block:
    def __init__(self, trials: int):
        self.trials = trials
        self.net = nn.LSTM(FEATURES * trials, WIDTH * trials, num_layers=2, batch_first=True, dropout=0.2)
        self.heads = nn.Conv1d(WIDTH * trials, TARGETS * trials, 1, groups=trials)
        self.masks = {}
        for name, p in self.net.named_parameters():
            if p.dim() == 2:  # (4 gates x trials x WIDTH, trials x inputs): keep each trial's block
                rows = torch.arange(p.shape[0]) % (WIDTH * trials) // WIDTH
                cols = torch.arange(p.shape[1]) // (p.shape[1] // trials)
                self.masks[name] = (rows[:, None] == cols[None, :]).float()
                with torch.no_grad():
                    p.mul_(self.masks[name])
        self.optimizer = _rmsprop([*self.net.parameters(), *self.heads.parameters()])

    def step(self, x: torch.Tensor, y: torch.Tensor) -> None:
        # x (trials, batch, window, features) -> (batch, window, trials x features)
        joined = x.permute(1, 2, 0, 3).reshape(BATCH, WINDOW, -1)
        self.optimizer.zero_grad(set_to_none=True)
        hidden = self.net(joined)[0]  # (batch, window, trials x width)
        out = self.heads(hidden.transpose(1, 2)).reshape(BATCH, self.trials, TARGETS, WINDOW)
        loss = ((out.permute(1, 0, 3, 2) - y) ** 2).mean() * self.trials  # each trial's mean, summed
        loss.backward()
        for name, p in self.net.named_parameters():
            if name in self.masks and p.grad is not None:
                p.grad.mul_(self.masks[name])
        self.optimizer.step()


class Batched:
    def __init__(self, trials: int):
        def stacked(*shape):
            return nn.Parameter(torch.empty(trials, *shape).uniform_(-(WIDTH**-0.5), WIDTH**-0.5))

        self.layers = [
            (stacked(FEATURES, 4 * WIDTH), stacked(WIDTH, 4 * WIDTH), stacked(1, 4 * WIDTH)),
            (stacked(WIDTH, 4 * WIDTH), stacked(WIDTH, 4 * WIDTH), stacked(1, 4 * WIDTH)),
        ]
        self.head = (stacked(WIDTH, TARGETS), stacked(1, TARGETS))
        self.optimizer = _rmsprop([p for layer in self.layers for p in layer] + list(self.head))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        trials = x.shape[0]
        sequence = x.reshape(trials, BATCH * WINDOW, -1)
        for index, (w_in, w_hidden, bias) in enumerate(self.layers):
            if index:
                sequence = nn.functional.dropout(sequence, 0.2, training=True)
            gates_in = torch.baddbmm(bias, sequence, w_in).reshape(trials, BATCH, WINDOW, 4 * WIDTH)
            h = x.new_zeros(trials, BATCH, WIDTH)
            c = x.new_zeros(trials, BATCH, WIDTH)
            outputs = []
            for t in range(WINDOW):
                gates = gates_in[:, :, t] + torch.bmm(h, w_hidden)
                i, f, g, o = gates.chunk(4, dim=-1)
                c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
                h = torch.sigmoid(o) * torch.tanh(c)
                outputs.append(h)
            sequence = torch.stack(outputs, dim=2).reshape(trials, BATCH * WINDOW, WIDTH)
        w, b = self.head
        return torch.baddbmm(b, sequence, w).reshape(trials, BATCH, WINDOW, TARGETS)

    def step(self, x: torch.Tensor, y: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        loss = ((self.forward(x) - y) ** 2).mean() * x.shape[0]
        loss.backward()
        self.optimizer.step()


class VMapped:
    def __init__(self, trials: int):
        from torch.func import stack_module_state

        modules = [nn.Sequential(_LastOutput(), nn.Linear(WIDTH, TARGETS)) for _ in range(trials)]
        self.params, self.buffers = stack_module_state(modules)
        self.base = copy.deepcopy(modules[0]).to("meta")
        self.optimizer = _rmsprop(list(self.params.values()))

    def step(self, x: torch.Tensor, y: torch.Tensor) -> None:
        from torch.func import functional_call, grad, vmap

        def loss(params, buffers, xs, ys):
            return ((functional_call(self.base, (params, buffers), (xs,)) - ys) ** 2).mean()

        grads = vmap(grad(loss))(self.params, self.buffers, x, y)  # each trial's gradient, stacked
        for name, p in self.params.items():
            p.grad = grads[name]
        self.optimizer.step()


class _LastOutput(nn.Module):
    """An LSTM whose forward returns its output sequence alone (for ``nn.Sequential``)."""

    def __init__(self):
        super().__init__()
        self.rnn = nn.LSTM(FEATURES, WIDTH, num_layers=2, batch_first=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.rnn(x)[0]


FORMS = {"sequential": Sequential, "block": Block, "bmm": Batched, "vmap": VMapped}


def time_form(form, trials: int, batches: int) -> float:
    """Milliseconds a training step costs each trial, over ``batches`` steps after a warm-up."""
    x = torch.randn(trials, BATCH, WINDOW, FEATURES)
    y = torch.randn(trials, BATCH, WINDOW, TARGETS)
    for _ in range(3):
        form.step(x, y)
    start = time.perf_counter()
    for _ in range(batches):
        form.step(x, y)
    return (time.perf_counter() - start) / batches / trials * 1e3


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--batches", type=int, default=30)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", message="There is a performance drop")  # vmap's loop over trials
    for threads in args.threads:
        torch.set_num_threads(threads)
        torch.manual_seed(0)
        forms = {name: cls(args.trials) for name, cls in FORMS.items()}
        times: dict[str, list[float]] = {name: [] for name in forms}
        for _ in range(args.repeats):  # the forms interleaved, so a busy spell costs them alike
            for name, form in forms.items():
                times[name].append(time_form(form, args.trials, args.batches))
        base = statistics.median(times["sequential"])
        print(f"{threads} thread(s), {args.trials} trials: ms a step a trial, min / median; speed-up over sequential")
        for name, values in times.items():
            median = statistics.median(values)
            print(f"  {name:<10} {min(values):7.2f} / {median:7.2f}   {base / median:5.2f}x", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
