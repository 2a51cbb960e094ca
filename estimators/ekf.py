"""A system-identification extended Kalman filter on the walker's own contact physics.

The state is x = (slope [rad], ln kp [ln N/m], h [m]): the ground's slope and stiffness under the
hip, and the hip's height above that ground. The ground is one line through the point below the
hip, so both feet, at every step of the window, press into the same line; that shared geometry is
what makes slope (and the sinkage that, against the force, gives kp) observable.

Process (section 4.1.2: slope and kp are constant on each segment): slope and ln kp are random
walks whose variance is that of a segment switch times the chance of one, dx_hip / segment length;
h follows the hip over the ground, h' = h + dz_hip - tan(slope) * dx_hip, the hip's displacement
integrated (trapezoid) from its velocity, hip_v = torso_v - c * omega * (cos theta, -sin theta).

Measurement (section 3.2): the force blocks, each the sum of (fx + fz) over its sole vertices
averaged over the interval since the previous sample. The kinematics (thigh, shin and foot pitch
and rates) place every sole vertex relative to the hip; a cubic Hermite curve through the two
samples' positions and velocities places it inside the interval. A vertex at depth d below the
line pushes back F_n = kp * (d + kd_ratio * dd/dt) when touching (d > 0), clipped >= 0, and a block
reads (cos - sin)(slope) * F_n summed over its vertices. Both switches are smoothed over a few mm
(``smooth``): with hard ones a vertex the model puts just above the ground has no gradient, so the
filter only ever hears "less force" at the contact's edges and drifts to soft ground. Friction is
not modelled (its anchors are history the features do not hold); it is measurement noise.

Fitted on the training split (labels are never read at predict time): one scale calibration of
the measurement model, kp_model = scale * kp, by a fixed-point iteration that makes the free
filter's ln kp unbiased on ``fit_windows`` training windows on one segment (at 30 Hz the model
misses force the true kp makes; the scale comes out near 0.8; without kp labels it stays 1).
The windows are drawn (``seed``) from 4 * fit_windows random ones; three filter runs over them
take ~5 s whatever the size of the split.
R = r_inflation * (a + b F^2) a block, a = (40 N)^2, b = 0.1: the model's residuals at the true
state on a simulated walk (R fitted per block with slope and kp held at their labels made kp
worse: the free h absorbs part of the mismatch). Prior and Q come from the dataset's terrain
(slopes U[-m, m] in chunks m, 0, -m; kp U[lo, hi]); a Gaussian sum of ``n_models`` EKFs, weighted
by their innovation likelihoods, spans the kp range. The posterior sigma is read from P, then
calibrated on validation walks (``walkbench.estimators.uncertainty``, with the posterior as its base): read
raw, the stiffness's is too narrow (on the paper data error / sigma has a spread of ~1.5, not 1).

The walker's geometry, the sampling rate, the contact damping and the terrain ranges are the
dataset's: ``fit`` reads them from ``train.info`` (a ``DatasetInfo`` the harness builds from the
manifest), never from the manifest itself.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from threadpoolctl import threadpool_limits

from .base import BaseEstimator, Progress, load_arrays, save_arrays
from .ekf_model import (
    BOUNDS,
    FEET,
    LOG_KP,
    R_FLOOR,
    R_RELATIVE,
    SLOPE,
    GroundEKF,
    bank,
    contact_model,
    model_constants,
    sole_kinematics,
)
from .params import in_range
from .stream import InputShape
from .uncertainty import calibrate
from .windows import Windows, WindowSet, iter_windows

if TYPE_CHECKING:
    from .stream import Streamer

#: Validation windows the posterior sigma is calibrated on: fewer than the other estimators' (a
#: window is a whole filter run), still 1,500 in each half of the walks.
CALIBRATION_WINDOWS = 3000


#: The continuous parameters' ranges (low, high, unit). Bounded, not merely positive: far outside
#: these the filter's arithmetic overflows or its covariance becomes singular, which would end a run
#: only after its work. The tests fit the filter at both ends of each.
PARAM_BOUNDS: dict[str, tuple[float, float, str]] = {
    "smooth": (1e-6, 0.1, "m"),
    "q_height": (1e-9, 0.1, "m"),
    "h_sigma": (1e-6, 1.0, "m"),
    "r_inflation": (1e-3, 1e3, "a factor"),
}


class EKF(BaseEstimator):
    """Slope and stiffness from the soles' force against their sinkage into one ground line."""

    name = "ekf"
    trains_in_epochs = False
    #: A filter: it streams one step a sample (``predict`` re-runs a whole window from the prior).
    stream_modes = ("stateful",)
    param_checks = {
        "n_sub": (in_range(1, 100), "in [1, 100]"),
        "n_models": (in_range(1, 100), "in [1, 100]"),
        "fit_windows": (in_range(1, 1_000_000), "in [1, 1000000]"),
        "calibration_windows": (in_range(2, 1_000_000), "in [2, 1000000]"),
        **{name: (in_range(lo, hi), f"in [{lo:g}, {hi:g}] ({unit})") for name, (lo, hi, unit) in PARAM_BOUNDS.items()},
    }

    def __init__(
        self,
        *,
        n_sub: int = 4,
        smooth: float = 5e-3,
        n_models: int = 3,
        fit_windows: int = 200,
        q_height: float = 1e-3,
        h_sigma: float = 0.03,
        r_inflation: float = 2.0,
        calibration_windows: int = CALIBRATION_WINDOWS,
        seed: int = 0,
    ):
        self.n_sub = n_sub  # Hermite points a sample interval
        self.smooth = smooth  # m: width of the smoothed contact switches
        self.n_models = n_models  # EKFs in the Gaussian sum over kp
        self.fit_windows = fit_windows  # training windows the stiffness scale is fitted on
        self.q_height = q_height  # m a sample: drift of the integrated hip height
        self.h_sigma = h_sigma  # m: prior sigma of the hip's height above the ground
        self.r_inflation = r_inflation  # R times this: residuals correlate over time and blocks
        self.calibration_windows = calibration_windows  # validation windows the sigma is calibrated on
        self.seed = seed

    @classmethod
    def test_params(cls) -> dict[str, Any]:
        # A tenth of a second a window: the tests calibrate on a few hundred, not thousands.
        return {**cls.quick_params(), "calibration_windows": 200}

    @classmethod
    def quick_params(cls) -> dict[str, Any]:
        return {"fit_windows": 12, "n_models": 1}

    def skip(self, spec: Any) -> tuple[bool, str | None]:
        if spec["features"] != "all":
            return True, "the EKF needs both feature groups: state (kinematics) and forces"
        return False, None

    # -- fitting ------------------------------------------------------------------------------
    def fit(self, train: WindowSet, val: WindowSet | None = None, *, progress: Progress = False) -> EKF:
        if train.info is None:
            raise ValueError(
                "the EKF needs the dataset's physical constants (train.info, a DatasetInfo); "
                "window sets from walkbench.harness.data.load_splits carry them"
            )
        names = train.feature_names
        needed = ["torso_vx", "torso_vz", "torso_angle", "torso_angvel"]
        needed += [
            f"{f}_{b}_{q}" for f in FEET for b in ("upper_leg", "lower_leg", "foot") for q in ("angle", "angvel")
        ]
        forces = [n for n in names if n.startswith(("r_foot_force", "l_foot_force"))]
        missing = [n for n in needed if n not in names] + ([] if forces else ["r_foot_force*", "l_foot_force*"])
        if missing:
            raise ValueError(f"the EKF needs the state and force features; missing: {', '.join(missing)}")
        self.column_names_ = needed + forces
        self.columns_ = np.array([names.index(n) for n in self.column_names_])
        self.feature_mean_ = np.asarray(train.feature_mean, dtype=np.float64)[self.columns_]
        self.feature_std_ = np.asarray(train.feature_std, dtype=np.float64)[self.columns_]
        self.const_ = model_constants(train.info)
        self.target_names_ = list(train.target_names)
        self.target_mean_ = np.asarray(train.target_mean, dtype=np.float64)
        self.target_std_ = np.asarray(train.target_std, dtype=np.float64)
        self.n_blocks_ = len(forces)
        self.stiffness_scale_ = 1.0  # without kp labels (targets "slope") it stays 1
        pick, labels = self._one_segment_windows(train, np.random.default_rng(self.seed))
        if len(pick) and not np.isnan(labels[:, LOG_KP]).all():
            windows = train.X[pick]
            with threadpool_limits(1):
                for _ in range(3):  # fixed point: scale *= exp(bias of the filter's ln kp)
                    bias = np.mean(self._run(windows)[0][:, LOG_KP] - labels[:, LOG_KP])
                    self.stiffness_scale_ = float(np.clip(self.stiffness_scale_ * np.exp(bias), 0.2, 5.0))
        self.fitted_ = True
        # The posterior sigma, calibrated on validation walks (without them, the raw posterior's).
        self.sigma_ = None if val is None else calibrate(val, self._posterior, windows=self.calibration_windows)
        return self

    def _one_segment_windows(self, train: WindowSet, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Up to ``fit_windows`` training windows on one segment and their labels (n, 2), NaN if absent."""
        pick = rng.permutation(len(train))[: 4 * self.fit_windows]
        seq = train.y_seq[pick].astype(np.float64)
        steady = np.all(np.abs(seq - seq[:, -1:]) < 1e-6, axis=(1, 2))
        pick = np.sort(pick[steady][: self.fit_windows] if steady.any() else pick[: self.fit_windows])
        phys = train.y[pick].astype(np.float64) * self.target_std_ + self.target_mean_
        labels = np.full((len(pick), 2), np.nan)
        for j, name in enumerate(self.target_names_):
            labels[:, SLOPE if name == "slope" else LOG_KP] = (
                np.radians(phys[:, j]) if name == "slope" else np.log(np.maximum(phys[:, j], 1.0))
            )
        return pick, labels

    # -- the filter ---------------------------------------------------------------------------
    def _run(self, X: Windows) -> tuple[np.ndarray, np.ndarray]:
        """Filter every window of X; posterior means and variances of (slope, ln kp), (n, 2) each."""
        const, col = self.const_, {name: i for i, name in enumerate(self.column_names_)}
        n_blocks = self.n_blocks_
        switch = np.asarray(const["switch_var"]) / const["segment_length"]  # rad^2 or ln^2 per m
        to_model = np.array([0.0, math.log(self.stiffness_scale_), 0.0])  # state -> model's ln kp
        bank_mean, bank_var = self.bank()
        means, variances = [], []
        for chunk in iter_windows(X, size=256):
            phys = chunk[..., self.columns_].astype(np.float64) * self.feature_std_ + self.feature_mean_
            kin = sole_kinematics(phys, col, const, self.n_sub)
            for i in range(len(chunk)):
                bank = []
                for start, var in zip(bank_mean, bank_var):
                    ekf = GroundEKF(dim_x=3, dim_z=n_blocks)
                    ekf.x = np.append(start, -kin["Z"][i, 0].min() - 0.01)  # m: the lowest vertex, 1 cm in
                    ekf.P = np.diag(np.append(var, self.h_sigma**2))
                    bank.append(ekf)
                log_weight = np.zeros(len(bank))
                for k in range(chunk.shape[1]):
                    if k:
                        dx, dz = kin["hip"][i, k]
                        Q = np.diag(np.append(switch * abs(dx), self.q_height**2))
                        for ekf in bank:
                            ekf.Q = Q
                            ekf.predict(u=(dx, dz))
                    states = np.array([e.x for e in bank]) + to_model
                    hxs, Hs = contact_model(
                        states,
                        kin["X"][i, k],
                        kin["Z"][i, k],
                        kin["VX"][i, k],
                        kin["VZ"][i, k],
                        const["kd_ratio"],
                        n_blocks,
                        self.smooth,
                    )
                    z = kin["blocks"][i, k]
                    r_diag = self.r_inflation * (R_FLOOR + R_RELATIVE * hxs**2)
                    for ekf, hx, H, r in zip(bank, hxs, Hs, r_diag):
                        ekf.update(z, lambda _x, H=H: H, lambda _x, hx=hx: hx, R=np.diag(r))
                        ekf.x = np.clip(ekf.x, BOUNDS[0], BOUNDS[1])
                    if len(bank) > 1:  # each EKF's innovation log-likelihood
                        y, SI = np.array([e.y for e in bank]), np.array([e.SI for e in bank])
                        log_weight -= 0.5 * (np.einsum("mi,mij,mj->m", y, SI, y) - np.linalg.slogdet(SI)[1])
                weight = np.exp(log_weight - log_weight.max())
                weight /= weight.sum()
                x = np.array([e.x[:2] for e in bank])
                mean = weight @ x
                means.append(mean)
                variances.append(weight @ (np.array([np.diag(e.P)[:2] for e in bank]) + (x - mean) ** 2))
        return np.array(means).reshape(-1, 2), np.array(variances).reshape(-1, 2)

    def bank(self) -> tuple[np.ndarray, np.ndarray]:
        """The Gaussian sum's start means and variances, (M, 2) each (``ekf_model.bank``)."""
        return bank(self.const_, self.n_models)

    # -- prediction ---------------------------------------------------------------------------
    def predict(self, X: Windows, return_std: bool = False) -> Any:
        self._check_fitted()
        mean, posterior = self._posterior(X)
        if not return_std:
            return mean
        return mean, (posterior if self._calibration() is None else self._widen(self._sigma(mean, posterior), X))

    def _posterior(self, X: Windows) -> tuple[np.ndarray, np.ndarray]:
        """The filters' posterior means and sigmas, normalised, before calibration."""
        with threadpool_limits(1):  # the 22 x 22 inverses a step are too small to gain from threads
            state, var = self._run(X)
        return self.normalised(state, var)

    def normalised(self, state: np.ndarray, var: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior means and variances of (slope, ln kp), (n, 2) each, as the targets' normalised
        means and sigmas, (n, n_targets) each."""
        slope_deg, slope_sd = np.degrees(state[:, SLOPE]), np.degrees(np.sqrt(var[:, SLOPE]))
        # ln kp ~ N(m, v): kp has mean exp(m + v/2) and sd mean * sqrt(exp(v) - 1).
        kp = np.exp(state[:, LOG_KP] + var[:, LOG_KP] / 2)
        kp_sd = kp * np.sqrt(np.expm1(var[:, LOG_KP]))
        phys = {"slope": (slope_deg, slope_sd), "compliance": (kp, kp_sd)}
        scaled = zip(self.target_names_, self.target_mean_, self.target_std_)
        mean = np.stack([(phys[n][0] - m) / s for n, m, s in scaled], axis=1)
        return mean, np.stack([phys[n][1] / s for n, s in zip(self.target_names_, self.target_std_)], axis=1)

    def _stream(self, mode: str) -> Streamer:
        """``stateful``: the filters stepped once a sample and carried (``walkbench.estimators.ekf_stream``)."""
        from .ekf_stream import EKFStreamer

        assert self.input_shape_ is not None  # stream() checked it
        return EKFStreamer(self, InputShape(*self.input_shape_))

    # -- persistence --------------------------------------------------------------------------
    def _save_state(self, folder: Path) -> dict[str, Any]:
        save_arrays(
            folder / "state.npz",
            columns=self.columns_,
            feature_mean=self.feature_mean_,
            feature_std=self.feature_std_,
            target_mean=self.target_mean_,
            target_std=self.target_std_,
        )
        return {
            "const": self.const_,
            "column_names": self.column_names_,
            "target_names": self.target_names_,
            "stiffness_scale": self.stiffness_scale_,
            "n_blocks": self.n_blocks_,
        }

    def _load_state(self, folder: Path, state: dict[str, Any]) -> None:
        arrays = load_arrays(folder / "state.npz")
        self.columns_, self.n_blocks_ = arrays["columns"], int(state["n_blocks"])
        self.feature_mean_, self.feature_std_ = arrays["feature_mean"], arrays["feature_std"]
        self.target_mean_, self.target_std_ = arrays["target_mean"], arrays["target_std"]
        self.const_, self.column_names_ = state["const"], list(state["column_names"])
        self.target_names_, self.stiffness_scale_ = list(state["target_names"]), float(state["stiffness_scale"])
