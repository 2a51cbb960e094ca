"""The EKF's model of the walk, shared by the estimator (``ekf``) and its streamer (``ekf_stream``):
the state (slope, ln kp, hip height), the constants a dataset gives it, the soles' kinematics from
the sensor stream, the spring-damper contact model it is measured through, one extended Kalman
filter over that state, and the Gaussian sum's starting bank over the kp range.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from .dataset_info import DatasetInfo

FEET = ("r", "l")
SLOPE, LOG_KP, HEIGHT = range(3)
R_FLOOR, R_RELATIVE = 40.0**2, 0.1  # N^2, -: a block's model error, R = a + b F^2
BOUNDS = np.array([[-0.35, math.log(50.0), 0.2], [0.35, math.log(1e6), 1.5]])  # a guard, not a prior


def model_constants(info: DatasetInfo) -> dict[str, Any]:
    """What the model needs from the dataset: geometry (m), kd_ratio (s), dt (s), terrain prior.

    A plain JSON-able dict: it is saved with the model (``state.const``) and read back by ``load``."""
    slope_max = math.radians(info.slope_max)
    ln_mean, ln_var = ln_uniform_moments(*info.stiffness)
    heel, length = info.heel_behind_ankle, info.foot_length
    return {
        "dt": info.dt,
        "kd_ratio": float(info.kd_ratio),
        "torso_com": info.torso_length / 2.0,
        "thigh": info.upper_leg_length,
        "shin": info.lower_leg_length,
        "sole_z": -info.foot_height,
        "sole_x": np.linspace(-heel, length - heel, int(info.sole_vertices)).tolist(),
        "segment_length": float(info.segment_length),
        "kp_range": list(info.stiffness),
        # Slopes m, 0, -m with m ~ U[-s, s]: E[slope^2] = 2/9 s^2; a switch changes the slope by
        # m, m or m + m', E[change^2] = 4/9 s^2. kp ~ U[lo, hi] afresh on every segment.
        "prior_mean": [0.0, ln_mean],
        "prior_var": [2 / 9 * slope_max**2 + 1e-8, ln_var],
        "switch_var": [4 / 9 * slope_max**2 + 1e-8, 2 * ln_var],
    }


def ln_uniform_moments(lo: float, hi: float) -> tuple[float, float]:
    """Mean and variance of ln kp for kp ~ U[lo, hi] (a floor keeps one fixed kp well posed)."""
    if hi - lo < 1e-6 * lo:
        return math.log(lo), 1e-6
    antiderivative_ln = lambda k: k * math.log(k) - k
    antiderivative_ln2 = lambda k: k * (math.log(k) ** 2 - 2 * math.log(k) + 2)
    mean = (antiderivative_ln(hi) - antiderivative_ln(lo)) / (hi - lo)
    second = (antiderivative_ln2(hi) - antiderivative_ln2(lo)) / (hi - lo)
    return mean, max(second - mean**2, 1e-6)


def sole_kinematics(phys: np.ndarray, col: dict, const: dict, n_sub: int) -> dict:
    """Every sole vertex through each sample interval, relative to the hip at the interval's end.

    ``phys`` (n, window, c) features in physical units. Returns X, Z (n, window, n_sub, 2V) in m,
    VX, VZ the same in m/s (world frame), ``hip`` (n, window, 2) the hip's displacement over each
    interval (m; the first one extrapolated backwards) and ``blocks`` (n, window, 2B): the sum of
    fx + fz (N) over each block's vertices.
    """
    get = lambda name: phys[..., col[name]]
    dt, theta, omega = const["dt"], get("torso_angle"), get("torso_angvel")
    hip_v = np.stack(
        [
            get("torso_vx") - const["torso_com"] * omega * np.cos(theta),
            get("torso_vz") + const["torso_com"] * omega * np.sin(theta),
        ],
        axis=-1,
    )
    x, z = np.asarray(const["sole_x"]), const["sole_z"]
    rels, vels = [], []
    for foot in FEET:
        a1, w1 = get(f"{foot}_upper_leg_angle")[..., None], get(f"{foot}_upper_leg_angvel")[..., None]
        a2, w2 = get(f"{foot}_lower_leg_angle")[..., None], get(f"{foot}_lower_leg_angvel")[..., None]
        a3, w3 = get(f"{foot}_foot_angle")[..., None], get(f"{foot}_foot_angvel")[..., None]
        s3, c3 = np.sin(a3), np.cos(a3)
        ankle_x = -const["thigh"] * np.sin(a1) - const["shin"] * np.sin(a2)
        ankle_z = -const["thigh"] * np.cos(a1) - const["shin"] * np.cos(a2)
        ankle_vx = -const["thigh"] * np.cos(a1) * w1 - const["shin"] * np.cos(a2) * w2
        ankle_vz = const["thigh"] * np.sin(a1) * w1 + const["shin"] * np.sin(a2) * w2
        rels.append(np.stack([ankle_x + x * c3 + z * s3, ankle_z - x * s3 + z * c3], axis=-1))
        vels.append(np.stack([ankle_vx + w3 * (-x * s3 + z * c3), ankle_vz + w3 * (-x * c3 - z * s3)], axis=-1))
    rel = np.concatenate(rels, axis=-2)  # (n, window, 2V, 2)
    vel = np.concatenate(vels, axis=-2) + hip_v[..., None, :]
    hip = np.concatenate([hip_v[:, :1], (hip_v[:, 1:] + hip_v[:, :-1]) / 2], axis=1) * dt
    start = np.concatenate([rel[:, :1] - vel[:, :1] * dt, rel[:, :-1] - hip[:, 1:, None]], axis=1)
    start_v = np.concatenate([vel[:, :1], vel[:, :-1]], axis=1)
    start, start_v, rel, vel = (a[:, :, None] for a in (start, start_v, rel, vel))
    u = ((np.arange(n_sub) + 0.5) / n_sub)[:, None, None]  # Hermite parameter, (n_sub, 1, 1)
    pos = (
        (2 * u**3 - 3 * u**2 + 1) * start
        + (u**3 - 2 * u**2 + u) * dt * start_v
        + (3 * u**2 - 2 * u**3) * rel
        + (u**3 - u**2) * dt * vel
    )
    rate = 6 * (u - u**2) * (rel - start) / dt + (3 * u**2 - 4 * u + 1) * start_v + (3 * u**2 - 2 * u) * vel
    n_blocks = sum(1 for name in col if name.startswith("r_foot_force"))
    forces = np.stack([get(f"{f}_foot_force{k}") for f in FEET for k in range(n_blocks)], axis=-1)
    per_block = 2 * len(x) // n_blocks  # force components a block averages
    return {
        "X": pos[..., 0],
        "Z": pos[..., 1],
        "VX": rate[..., 0],
        "VZ": rate[..., 1],
        "hip": hip,
        "blocks": forces * per_block,
    }


def contact_model(states, X, Z, VX, VZ, kd_ratio: float, n_blocks: int, smooth: float):
    """Predicted block forces (M, 2B) in N and their Jacobians (M, 2B, 3), for M states (M, 3).

    X, Z, VX, VZ (n_sub, 2V): the sole vertices relative to the hip (m) and their velocities (m/s).
    The contact's two switches (touching: depth > 0; pushing: F_n > 0) are smoothed over ``smooth``
    metres, so a vertex just off the ground still tells the filter which way to move.
    """
    slope, ln_kp, h = (states[:, j, None, None] for j in range(3))
    c, s = np.cos(slope), np.sin(slope)
    depth = s * X - c * (h + Z)  # m below the ground line z = -h + tan(slope) * x
    load = depth + kd_ratio * (s * VX - c * VZ)  # m: F_n / kp
    tanh_depth = np.tanh(depth / (2 * smooth))
    touching = 0.5 * (1 + tanh_depth)  # logistic(depth / smooth)
    d_touching = (1 - tanh_depth**2) / (4 * smooth)
    pushing = np.logaddexp(0.0, load / smooth) * smooth  # softplus: max(0, load), smoothed
    d_pushing = touching * 0.5 * (1 + np.tanh(load / (2 * smooth)))
    d_depth_slope = s * (h + Z) + c * X
    d_load_slope = d_depth_slope + kd_ratio * (c * VX + s * VZ)
    # F_n / kp per vertex and its derivatives in slope and h, averaged over the interval, per block.
    parts = np.stack(
        [
            touching * pushing,
            d_touching * pushing * d_depth_slope + d_pushing * d_load_slope,
            -c * (d_touching * pushing + d_pushing),
        ]
    )
    per_block = X.shape[-1] // n_blocks
    parts = parts.reshape(3, len(states), -1, n_blocks, per_block).sum(axis=(2, 4)) / X.shape[0]
    total, d_total_slope, d_total_height = parts
    c, s, kp = c[:, 0], s[:, 0], np.exp(ln_kp[:, 0])
    lean = c - s  # fx + fz per newton of normal force
    hx = kp * lean * total
    return hx, np.stack([kp * (lean * d_total_slope - (s + c) * total), hx, kp * lean * d_total_height], axis=2)


class GroundEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the nonlinear process h' = h + dz - tan(slope) * dx; u = (dx, dz) in m."""

    def predict_x(self, u=0):
        dx, dz = u
        self.F[HEIGHT, SLOPE] = -dx / math.cos(self.x[SLOPE]) ** 2
        self.x[HEIGHT] += dz - math.tan(self.x[SLOPE]) * dx


def bank(const: dict[str, Any], models: int) -> tuple[np.ndarray, np.ndarray]:
    """Start means (M, 2) and variances (M, 2) of the Gaussian sum: M slices of the kp range."""
    if models == 1:
        return np.array([const["prior_mean"]]), np.array([const["prior_var"]])
    ln_lo, ln_hi = np.log(const["kp_range"])
    edges = np.linspace(ln_lo, ln_hi, models + 1)
    mean = np.stack([np.full(models, const["prior_mean"][0]), (edges[1:] + edges[:-1]) / 2], axis=1)
    var = np.stack([np.full(models, const["prior_var"][0]), np.diff(edges) ** 2 / 3 + 1e-6], axis=1)
    return mean, var
