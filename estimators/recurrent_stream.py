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
computed as ``0.5 + 0.5 tanh(a / 2)``, the halving folded into the weights, so each layer makes one
``tanh`` call over all its gates. The heads (Linear-ReLU-Linear a target) are two matvecs: the first
layers stacked, the second block-diagonal. Arithmetic is float32, as the module's (float64 took
twice as long a step at width 128); every buffer is allocated once.
"""

from __future__ import annotations

import numpy as np

from .stream import Estimate, check_sample


def _array(tensor) -> np.ndarray:
    return tensor.detach().cpu().numpy().astype(np.float64)


class _Layer:
    """One recurrent layer's stacked weights and its state buffers."""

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
        self.weight = np.ascontiguousarray(weight * scale[:, None], dtype=np.float32)
        self.bias = (bias * scale).astype(np.float32)
        self.xh = np.zeros(n_in + width, dtype=np.float32)  # [x, h]: h lives in its tail
        self.c = np.zeros(width, dtype=np.float32)
        self.gates = np.empty(4 * width, dtype=np.float32)

    def reset(self) -> None:
        self.xh[:] = 0.0
        self.c[:] = 0.0

    def step(self, x: np.ndarray) -> np.ndarray:
        """Take the layer's input ``(in,)``; return its new hidden state ``(H,)`` (a view: copy to keep)."""
        xh, gates, width = self.xh, self.gates, self.width
        xh[: self.n_in] = x
        np.matmul(self.weight, xh, out=gates)
        gates += self.bias
        h = xh[self.n_in :]
        if self.cell == "lstm":
            np.tanh(gates, out=gates)
            sig = gates.reshape(4, width)
            i, f, g, o = sig
            # sigma(.) = 0.5 + 0.5 * tanh(.) on i, f, o (their halving is in the weights).
            i *= 0.5
            i += 0.5
            f *= 0.5
            f += 0.5
            o *= 0.5
            o += 0.5
            self.c *= f
            i *= g
            self.c += i
            np.tanh(self.c, out=h)
            h *= o
        else:
            rz, n_x, n_h = gates[: 2 * width], gates[2 * width : 3 * width], gates[3 * width :]
            np.tanh(rz, out=rz)
            rz *= 0.5
            rz += 0.5
            r, z = rz[:width], rz[width:]
            n_h *= r
            n_x += n_h
            np.tanh(n_x, out=n_x)
            # h' = n + z * (h - n)
            h -= n_x
            h *= z
            h += n_x
        return h


class RecurrentStreamer:
    """``stateful`` for the LSTM and GRU (``estimators._torch.RecurrentNet``): one step a sample."""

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
        self.w1 = np.ascontiguousarray(np.concatenate([_array(lin.weight) for lin in first]), dtype=np.float32)
        self.b1 = np.concatenate([_array(lin.bias) for lin in first]).astype(np.float32)
        w2 = np.zeros((len(heads), len(heads) * width))
        for t, lin in enumerate(second):
            w2[t, t * width : (t + 1) * width] = _array(lin.weight)[0]
        self.w2 = w2.astype(np.float32)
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
        hidden = self._hidden
        np.matmul(self.w1, h, out=hidden)
        hidden += self.b1
        np.maximum(hidden, 0.0, out=hidden)
        np.matmul(self.w2, hidden, out=self._out)
        self._out += self.b2
        return Estimate(self._out.astype(np.float64), None)
