"""The EKF's ``stateful`` mode: its filters stepped once a sample and carried through the walk.

``predict`` filters each window afresh from the terrain prior (30 steps for one estimate, ~25 ms);
a filter needs no window: each sample is one predict and one update of the same Gaussian sum of
EKFs (``walkbench.estimators.ekf``), whose state is kept for the next sample. What makes it follow a terrain
change is the process noise: the variance of a segment switch per metre walked, times the hip's
displacement, keeps the posterior of slope and ln kp from collapsing.

A step's kinematics need the previous sample (the hip's displacement over the interval, the
Hermite curve's start), so the streamer keeps it; the first sample after ``reset`` extrapolates
backwards, as a window's first step does.

The Gaussian sum's weights are the models' innovation likelihoods. Summed over a walk of thousands
of samples, their log-weights would part without bound: one model would hold all the weight and
the others, once at zero, could never win it back when the ground changes. So the log-weights
forget: ``log w = lambda log w + log-likelihood`` with ``lambda = exp(-dt / weight_memory)``, a
memory of ``weight_memory`` seconds (1 s: the evidence a thesis window of 30 samples holds), and
they are shifted to a maximum of 0 every sample. They stay bounded (by the largest log-likelihood
gap over ``1 - lambda``), and the weights answer the last second of walking. (Re-mixing the models,
as an IMM does, was the alternative; it needs a switching matrix the terrain does not give.)

The update is written for this state of 3 (filterpy's generic one inverts the 22 x 22 innovation
covariance S): with R diagonal, the information form needs only 3 x 3 inverses,
``P' = (P^-1 + H' R^-1 H)^-1``, ``K = P' H' R^-1``, and the innovation likelihood comes from the
same pieces (Woodbury for ``y' S^-1 y``, the determinant lemma for ``log det S``). All models are
updated at once, as arrays ``(M, ...)``. It equals filterpy's Joseph-form update to rounding.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .ekf_model import BOUNDS, HEIGHT, R_FLOOR, R_RELATIVE, SLOPE, contact_model, sole_kinematics
from .stream import Estimate, InputShape, check_sample

if TYPE_CHECKING:
    from .ekf import EKF

#: s: how long the Gaussian sum's weights remember the evidence (one thesis window, 30 samples).
WEIGHT_MEMORY_S = 1.0


class EKFStreamer:
    """``stateful`` for the EKF: one predict and update of its Gaussian sum a sample."""

    mode = "stateful"

    def __init__(self, ekf: EKF, shape: InputShape, *, weight_memory: float = WEIGHT_MEMORY_S):
        self.ekf = ekf
        self.n_features = shape.n_features
        const = ekf.const_
        self.const = const
        self.col = {name: i for i, name in enumerate(ekf.column_names_)}
        self.switch = np.asarray(const["switch_var"]) / const["segment_length"]  # rad^2 or ln^2 per m
        self.to_model = np.array([0.0, math.log(ekf.stiffness_scale_), 0.0])  # state -> model's ln kp
        self.bank_mean, self.bank_var = ekf.bank()
        #: The weights' forgetting factor a sample (``math.inf`` memory: 1, they never forget).
        self.forgetting = math.exp(-const["dt"] / weight_memory)
        self.reset()

    def reset(self) -> None:
        self._previous: np.ndarray | None = None  # the last sample, physical units
        self.x = np.zeros((len(self.bank_mean), 3))  # (M, 3) each model's state
        self.P = np.zeros((len(self.bank_mean), 3, 3))
        self.log_weight = np.zeros(len(self.bank_mean))

    def update(self, sample: np.ndarray) -> Estimate:
        ekf = self.ekf
        z_scored = check_sample(sample, self.n_features)
        phys = z_scored[ekf.columns_].astype(np.float64) * ekf.feature_std_ + ekf.feature_mean_
        first = self._previous is None
        pair = phys[None, None] if self._previous is None else np.stack([self._previous, phys])[None]
        kin = {k: v[0, -1] for k, v in sole_kinematics(pair, self.col, self.const, ekf.n_sub).items()}
        self._previous = phys
        if first:
            self.x[:, :2] = self.bank_mean
            self.x[:, HEIGHT] = -kin["Z"].min() - 0.01  # m: the lowest vertex, 1 cm in
            self.P[:] = 0.0
            for m, var in enumerate(self.bank_var):
                self.P[m] = np.diag(np.append(var, ekf.h_sigma**2))
        else:
            self._predict(*kin["hip"])
        loglik = self._update(kin)
        if len(self.x) > 1:
            self.log_weight = self.forgetting * self.log_weight + loglik
            self.log_weight -= self.log_weight.max()
        weight = np.exp(self.log_weight)
        weight /= weight.sum()
        mean = weight @ self.x[:, :2]
        variance = weight @ (self.P[:, [0, 1], [0, 1]] + (self.x[:, :2] - mean) ** 2)
        out, std = ekf.normalised(mean[None], variance[None])
        return Estimate(out[0], std[0])

    def _predict(self, dx: float, dz: float) -> None:
        """The process: h' = h + dz - tan(slope) dx, slope and ln kp random walks (Q per metre walked)."""
        slope = self.x[:, SLOPE]
        F = np.broadcast_to(np.eye(3), self.P.shape).copy()
        F[:, HEIGHT, SLOPE] = -dx / np.cos(slope) ** 2
        self.x[:, HEIGHT] += dz - np.tan(slope) * dx
        self.P = F @ self.P @ F.transpose(0, 2, 1)
        self.P[:, [0, 1, 2], [0, 1, 2]] += np.append(self.switch * abs(dx), self.ekf.q_height**2)

    def _update(self, kin: dict) -> np.ndarray:
        """The measurement update of every model at once; returns their innovation log-likelihoods (M,)."""
        ekf = self.ekf
        hx, H = contact_model(
            self.x + self.to_model,
            kin["X"],
            kin["Z"],
            kin["VX"],
            kin["VZ"],
            self.const["kd_ratio"],
            ekf.n_blocks_,
            ekf.smooth,
        )
        r = ekf.r_inflation * (R_FLOOR + R_RELATIVE * hx**2)  # (M, 2B) the diagonal of R
        y = kin["blocks"][None] - hx  # (M, 2B) innovations
        HtRinv = H.transpose(0, 2, 1) / r[:, None, :]  # (M, 3, 2B)
        P_inv = np.linalg.inv(self.P)
        A = P_inv + HtRinv @ H  # (M, 3, 3) the posterior information
        P_post = np.linalg.inv(A)
        P_post = 0.5 * (P_post + P_post.transpose(0, 2, 1))
        b = np.einsum("mij,mj->mi", HtRinv, y)  # H' R^-1 y
        step = np.einsum("mij,mj->mi", P_post, b)  # K y
        # y' S^-1 y = y' R^-1 y - b' P' b (Woodbury); log det S = log det R + log det P + log det A.
        mahalanobis = np.einsum("mi,mi->m", y, y / r) - np.einsum("mi,mi->m", b, step)
        log_det_s = np.log(r).sum(axis=1) - np.linalg.slogdet(P_inv)[1] + np.linalg.slogdet(A)[1]
        self.x = np.clip(self.x + step, BOUNDS[0], BOUNDS[1])
        self.P = P_post
        return -0.5 * (mahalanobis + log_det_s)
