"""The recurrent nets' ``stateful`` mode: one recurrent step a sample, in numpy, from the module's weights.

The hidden state is carried from sample to sample and never reset inside a walk; ``reset`` starts
a walk from zero state, as training does (many-to-many over a window from zero state). So at the
k-th sample of a walk the estimate is the module's output at step k of the whole walk run at once,
``module(walk[None])[0, k]``: the net sees the walk from its start, not a window of it.

The gate equations are torch's (eval mode: no dropout):

- LSTM: ``(i, f, g, o) = W_ih x + b_ih + W_hh h + b_hh``; ``c = sigma(f) c + sigma(i) tanh(g)``;
  ``h = sigma(o) tanh(c)``.
- GRU: ``r = sigma(W_ir x + b_ir + W_hr h + b_hr)``, ``z`` likewise, ``n = tanh(W_in x + b_in +
  r * (W_hn h + b_hn))``, ``h = (1 - z) n + z h``.

Each layer is one matvec of ``[x, h]`` against its weights stacked side by side (the GRU's keeps
``W_in x`` and ``W_hn h`` as separate rows, as ``r`` multiplies only the latter). A logistic is
computed as ``0.5 + 0.5 tanh(a / 2)``, the halving folded into the weights, so each layer's gates
take one ``tanh`` pass. The heads (Linear-ReLU-Linear a target) are two matvecs: the first layers
stacked, the second block-diagonal. Arithmetic is float32, as the module's; every buffer is
allocated once.

A step is one compiled (numba) call: the matvecs run over the transposed weights, a column at a
time, so the inner loop is a contiguous multiply-add the compiler vectorises for the CPU it runs
on, and nothing goes through numpy's BLAS (whose kernel choice, and so its speed, depends on the
machine: an OpenBLAS held to an older core type took twice as long a step). ``tanh`` is a 13/6
rational approximation (Eigen's for float32, within a few float32 ulps of the exact value); over
a 600-sample walk the estimates stay within 1e-7 of torch's.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .stream import Estimate, check_sample

#: The compiled kernels' floating-point liberties: fused multiply-adds only (no reassociation).
_FASTMATH = {"contract"}
_CLAMP = np.float32(7.90531110763549805)  # beyond it float32 tanh is +-1


def _array(tensor) -> np.ndarray:
    return tensor.detach().cpu().numpy().astype(np.float64)


@njit(inline="always", fastmath=_FASTMATH, cache=True)
def _tanh(x):
    """float32 tanh as Eigen computes it: x P(x^2) / Q(x^2) on x clamped to +-7.905."""
    x = min(max(x, -_CLAMP), _CLAMP)
    x2 = x * x
    p = np.float32(-2.76076847742355e-16)
    p = p * x2 + np.float32(2.00018790482477e-13)
    p = p * x2 + np.float32(-8.60467152213735e-11)
    p = p * x2 + np.float32(5.12229709037114e-08)
    p = p * x2 + np.float32(1.48572235717979e-05)
    p = p * x2 + np.float32(6.37261928875436e-04)
    p = p * x2 + np.float32(4.89352455891786e-03)
    q = np.float32(1.19825839466702e-06)
    q = q * x2 + np.float32(1.18534705686654e-04)
    q = q * x2 + np.float32(2.26843463243900e-03)
    q = q * x2 + np.float32(4.89352518554385e-03)
    return x * p / q


@njit(inline="always", fastmath=_FASTMATH, cache=True)
def _matvec(weight_t, bias, x, out):
    """out = weight_t.T @ x + bias, a column of ``weight_t.T`` (a row of ``weight_t``) at a time."""
    out[:] = bias
    for j in range(weight_t.shape[0]):
        xj = x[j]
        for i in range(weight_t.shape[1]):
            out[i] += weight_t[j, i] * xj


@njit(fastmath=_FASTMATH, cache=True)
def _lstm_step(weight_t, bias, xh, n_in, c, gates):
    """One LSTM step: ``xh`` holds ``[x, h]``; ``h`` (its tail) and ``c`` are updated in place."""
    _matvec(weight_t, bias, xh, gates)
    width = c.shape[0]
    half = np.float32(0.5)
    for i in range(gates.shape[0]):
        gates[i] = _tanh(gates[i])
    for k in range(width):  # sigma(.) = 0.5 + 0.5 tanh(.) on i, f, o (their halving is in the weights)
        ck = (half + half * gates[width + k]) * c[k] + (half + half * gates[k]) * gates[2 * width + k]
        c[k] = ck
        gates[k] = _tanh(ck)
    for k in range(width):
        xh[n_in + k] = (half + half * gates[3 * width + k]) * gates[k]


@njit(fastmath=_FASTMATH, cache=True)
def _gru_step(weight_t, bias, xh, n_in, gates):
    """One GRU step: rows r, z (input and hidden summed), W_in x + b_in, W_hn h + b_hn."""
    _matvec(weight_t, bias, xh, gates)
    width = xh.shape[0] - n_in
    half = np.float32(0.5)
    for i in range(2 * width):
        gates[i] = half + half * _tanh(gates[i])
    for k in range(width):
        n = _tanh(gates[2 * width + k] + gates[k] * gates[3 * width + k])
        h = xh[n_in + k]
        xh[n_in + k] = n + gates[width + k] * (h - n)  # h' = (1 - z) n + z h


@njit(fastmath=_FASTMATH, cache=True)
def _heads(w1_t, b1, h, hidden, w2_t, b2, out):
    """The heads: hidden = relu(W1 h + b1), out = W2 hidden + b2."""
    _matvec(w1_t, b1, h, hidden)
    for i in range(hidden.shape[0]):
        hidden[i] = max(hidden[i], np.float32(0.0))
    _matvec(w2_t, b2, hidden, out)


class _Layer:
    """One recurrent layer's stacked weights (transposed, for ``_matvec``) and its state buffers."""

    def __init__(self, cell: str, w_ih: np.ndarray, w_hh: np.ndarray, b_ih: np.ndarray, b_hh: np.ndarray):
        width, n_in = w_hh.shape[1], w_ih.shape[1]
        self.cell, self.width, self.n_in = cell, width, n_in
        if cell == "lstm":
            weight = np.concatenate([w_ih, w_hh], axis=1)  # (4H, in + H), gates i, f, g, o
            bias = b_ih + b_hh
            scale = np.full(4 * width, 0.5)  # sigma(a) = 0.5 + 0.5 tanh(a / 2) for i, f, o
            scale[2 * width : 3 * width] = 1.0  # g: tanh itself
        else:
            # Rows: r and z (input and hidden summed), then W_in x + b_in, then W_hn h + b_hn.
            weight = np.zeros((4 * width, n_in + width))
            weight[: 2 * width, :n_in] = w_ih[: 2 * width]
            weight[: 2 * width, n_in:] = w_hh[: 2 * width]
            weight[2 * width : 3 * width, :n_in] = w_ih[2 * width :]
            weight[3 * width :, n_in:] = w_hh[2 * width :]
            bias = np.concatenate([b_ih[: 2 * width] + b_hh[: 2 * width], b_ih[2 * width :], b_hh[2 * width :]])
            scale = np.ones(4 * width)
            scale[: 2 * width] = 0.5  # r, z: logistic through tanh
        self.weight_t = np.ascontiguousarray((weight * scale[:, None]).T, dtype=np.float32)
        self.bias = (bias * scale).astype(np.float32)
        self.xh = np.zeros(n_in + width, dtype=np.float32)  # [x, h]: h lives in its tail
        self.c = np.zeros(width, dtype=np.float32)
        self.gates = np.empty(4 * width, dtype=np.float32)

    def reset(self) -> None:
        self.xh[:] = 0.0
        self.c[:] = 0.0

    def step(self, x: np.ndarray) -> np.ndarray:
        """Take the layer's input ``(in,)``; return its new hidden state ``(H,)`` (a view: copy to keep)."""
        self.xh[: self.n_in] = x
        if self.cell == "lstm":
            _lstm_step(self.weight_t, self.bias, self.xh, self.n_in, self.c, self.gates)
        else:
            _gru_step(self.weight_t, self.bias, self.xh, self.n_in, self.gates)
        return self.xh[self.n_in :]


class RecurrentStreamer:
    """``stateful`` for the LSTM and GRU (``walkbench.estimators._torch.RecurrentNet``): one step a sample."""

    mode = "stateful"

    def __init__(self, module, cell: str):
        rnn = module.rnn
        self.n_features = rnn.input_size
        self.layers = [
            _Layer(
                cell,
                *(_array(getattr(rnn, f"{name}_l{k}")) for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")),
            )
            for k in range(rnn.num_layers)
        ]
        heads = module.heads
        first = [head[0] for head in heads]
        second = [head[2] for head in heads]
        width = first[0].out_features
        w1 = np.concatenate([_array(lin.weight) for lin in first])
        self.w1_t = np.ascontiguousarray(w1.T, dtype=np.float32)
        self.b1 = np.concatenate([_array(lin.bias) for lin in first]).astype(np.float32)
        w2 = np.zeros((len(heads), len(heads) * width))
        for t, lin in enumerate(second):
            w2[t, t * width : (t + 1) * width] = _array(lin.weight)[0]
        self.w2_t = np.ascontiguousarray(w2.T, dtype=np.float32)
        self.b2 = np.concatenate([_array(lin.bias) for lin in second]).astype(np.float32)
        self._hidden = np.empty(len(heads) * width, dtype=np.float32)
        self._out = np.empty(len(heads), dtype=np.float32)

    def reset(self) -> None:
        for layer in self.layers:
            layer.reset()

    def update(self, sample: np.ndarray) -> Estimate:
        h = check_sample(sample, self.n_features)
        for layer in self.layers:
            h = layer.step(h)
        _heads(self.w1_t, self.b1, h, self._hidden, self.w2_t, self.b2, self._out)
        return Estimate(self._out.astype(np.float64), None)
