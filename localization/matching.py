"""Map matching: which remembered sightings are which landmarks, and where that puts the rover.

Every combination of up to `max_landmarks` observations and one candidate identity each (no
landmark twice) is fitted to the map by a weighted rigid transform b = R a + t (Kabsch / Sorkine:
H = sum w a' b'^T = U W V^T, R = V diag(1, det(V U^T)) U^T so a reflection is never returned,
t = mean(b) - R mean(a), the dissertation's eq. 5.10 having a and b swapped). A combination
survives only if every one of its landmarks agrees with the map (chi-square gate on the
residual in the observation's covariance) and, given a prior pose, agrees with it in the
innovation covariance P + R (the prior's and the fit's). Survivors rank by more landmarks,
then higher certainty (product of the identities' certainties), then smaller residual. The fit is
vectorized over all combinations of a size; the search is exhaustive and its answer does not
depend on the order of the observations (they are sorted canonically first).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .detection import Observation


@dataclass(frozen=True)
class MatcherParams:
    max_landmarks: int = 5
    min_landmarks: int = 2
    min_landmarks_unprimed: int = 3  # without a prior pose known to `prior_std` [m]
    # a fit that starts the filter takes the balls seen while the picture smeared by at most
    # this [px] (the localizer's estimate, `Observation.smear_px`) when three of them make
    # one: turning fast, the balls' outlines read 0.3 to 1.3 px small in every sighting
    first_fix_smear_px: float = 4.0
    prior_std: float = 1.0
    prior_gate_chi2: float = 16.27  # 3 dof, 99.9 %: a fit must agree with the prior pose
    max_observations: int = 6  # the least uncertain remembered sightings considered
    gate_chi2: float = 9.21  # per landmark, 2 dof, 99 %
    map_sigma: float = 0.02  # landmark position uncertainty on the map [m]
    min_spread: float = 0.3  # observations of a fit must span at least this [m]


@dataclass(frozen=True)
class Match:
    """The best surviving combination: the observed pose (3,) [m, m, rad] and its covariance."""

    pose: np.ndarray
    cov: np.ndarray
    identities: tuple[str, ...]
    observations: tuple[Observation, ...]
    certainty: float
    residual: float
    combinations: int
    survivors: int


def rigid_fit(
    a: np.ndarray, b: np.ndarray, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (..., 2, 2) and translation (..., 2) with b ~ R a + t, for point sets (..., N, 2).

    Batched over leading axes. Weighted least squares; never a reflection.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    w = np.ones(a.shape[:-1]) if weights is None else np.broadcast_to(weights, a.shape[:-1])
    w = w / w.sum(axis=-1, keepdims=True)
    a_mean = (w[..., None] * a).sum(axis=-2)
    b_mean = (w[..., None] * b).sum(axis=-2)
    a0, b0 = a - a_mean[..., None, :], b - b_mean[..., None, :]
    h = (w[..., None, None] * a0[..., :, None] * b0[..., None, :]).sum(axis=-3)  # eq. 5.13
    u, _, vt = np.linalg.svd(h)
    v = np.swapaxes(vt, -1, -2)
    ut = np.swapaxes(u, -1, -2)
    sign = np.sign(np.linalg.det(v @ ut))
    sign = np.where(sign == 0, 1.0, sign)
    fix = np.zeros(h.shape)
    fix[..., 0, 0] = 1.0
    fix[..., 1, 1] = sign  # the reflection guard (eq. 5.9)
    r = v @ fix @ ut
    t = b_mean - (r @ a_mean[..., None])[..., 0]  # t = mean(b) - R mean(a)
    return r, t


def pose_covariances(
    heading: np.ndarray, a: np.ndarray, covs: np.ndarray, map_sigma: float
) -> np.ndarray:
    """(M, 3, 3) covariances of M fitted poses from observations a (M, N, 2), covs (M, N, 2, 2).

    Gauss-Newton: residual_i = R(theta) a_i + t - b_i, J_i = [I, dR/dtheta a_i], and
    cov = (sum J_i^T (R C_i R^T + s^2 I)^-1 J_i)^-1.
    """
    c, s = np.cos(heading), np.sin(heading)
    r = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)[:, None]  # (M, 1, 2, 2)
    dr = np.stack([np.stack([-s, -c], -1), np.stack([c, -s], -1)], -2)[:, None]
    m, n = a.shape[:2]
    jac = np.zeros((m, n, 2, 3))
    jac[..., 0, 0] = jac[..., 1, 1] = 1.0
    jac[..., :, 2] = (dr @ a[..., None])[..., 0]
    weight = np.linalg.inv(r @ covs @ np.swapaxes(r, -1, -2) + map_sigma**2 * np.eye(2))
    info = (np.swapaxes(jac, -1, -2) @ weight @ jac).sum(axis=1)
    return np.linalg.inv(info + 1e-12 * np.eye(3))


def pose_covariance(
    pose: np.ndarray, a: np.ndarray, covs: np.ndarray, map_sigma: float
) -> np.ndarray:
    """(3, 3) covariance of one fitted pose (3,) from a (N, 2), covs (N, 2, 2); see above."""
    return pose_covariances(np.array([pose[2]]), a[None], covs[None], map_sigma)[0]


class Matcher:
    """Matches observations (rover frame) to map landmarks {id: (x, y)} [m]."""

    def __init__(self, landmarks: dict[str, tuple[float, float]], params: MatcherParams) -> None:
        self.landmarks, self.params = dict(landmarks), params
        self._names = sorted(self.landmarks)
        self._index = {name: i for i, name in enumerate(self._names)}
        self._points = np.array([self.landmarks[n] for n in self._names], dtype=float).reshape(
            -1, 2
        )

    def match(
        self,
        observations: list[Observation],
        prior: tuple[np.ndarray, np.ndarray] | None = None,
        fresh: list[bool] | None = None,
    ) -> Match | None:
        """The best surviving combination, or None if none survives.

        With `fresh` flags (one per observation), a combination must hold at least one fresh
        sighting: a fit of old ones alone repeats what the filter already knows.

        With a prior pose (3,) and covariance (3, 3), combinations that agree with it win over
        those that do not (the best disagreeing one is still returned when none agrees: the
        filter's gate rejects it, and a run of such is how a kidnapped rover recovers). Without
        a prior known to `prior_std`, a fit needs `min_landmarks_unprimed` landmarks.
        """
        p = self.params
        primed = (
            prior is not None
            and math.sqrt(max(float(np.linalg.eigvalsh(prior[1][:2, :2])[-1]), 0.0)) <= p.prior_std
        )
        min_landmarks = (
            p.min_landmarks if primed else max(p.min_landmarks, p.min_landmarks_unprimed)
        )
        flags = [True] * len(observations) if fresh is None else list(fresh)
        usable = [
            (o, f)
            for o, f in zip(observations, flags, strict=True)
            if any(n in self._index for n, _ in o.candidates)
        ]
        usable.sort(key=lambda of: (float(np.trace(of[0].covariance)), _canonical(of[0]), of[1]))
        picked = sorted(usable[: p.max_observations], key=lambda of: (_canonical(of[0]), of[1]))
        chosen = [o for o, _ in picked]
        is_fresh = np.array([f for _, f in picked], dtype=bool)
        if len(chosen) < min_landmarks or not is_fresh.any():
            return None
        positions = np.array([o.position for o in chosen])
        covs = np.array([o.covariance for o in chosen])
        weights_inv = np.linalg.inv(covs + p.map_sigma**2 * np.eye(2))
        fit_weight = 1.0 / np.trace(covs, axis1=1, axis2=2)
        candidates = [
            [(self._index[n], prob) for n, prob in o.candidates if n in self._index] for o in chosen
        ]
        tried = survivors = 0
        fallback: tuple | None = None  # the best map-consistent fit, if none agrees
        for size in range(min(p.max_landmarks, len(chosen)), min_landmarks - 1, -1):
            obs_idx, lm_idx, cert = _combinations(candidates, size)
            if not len(obs_idx):
                continue
            tried += len(obs_idx)
            a, b = positions[obs_idx], self._points[lm_idx]
            spread = np.ptp(a, axis=1).max(axis=1)
            r, t = rigid_fit(a, b, fit_weight[obs_idx])
            fitted = a @ np.swapaxes(r, 1, 2) + t[:, None, :]
            error = (fitted - b) @ r  # rows R^T e: the residual in the rover frame
            d2 = (error * (weights_inv[obs_idx] @ error[..., None])[..., 0]).sum(axis=2)
            ok = (
                (d2.max(axis=1) < p.gate_chi2)
                & (spread >= p.min_spread)
                & is_fresh[obs_idx].any(axis=1)
            )
            if not ok.any():
                continue
            survivors += int(ok.sum())
            total = d2.sum(axis=1)
            fit = (r, t, obs_idx, lm_idx, total, cert)
            agrees = (
                ok & self._agrees_with(prior, r, t, a, covs[obs_idx]) if prior is not None else ok
            )
            if fallback is None:
                fallback = (ok, fit)
            if agrees.any():
                # more landmarks rank first: the first size with a survivor holds the winner
                return self._build(agrees, fit, positions, covs, chosen, tried, survivors)
        if fallback is None:
            return None
        return self._build(fallback[0], fallback[1], positions, covs, chosen, tried, survivors)

    def _agrees_with(
        self,
        prior: tuple[np.ndarray, np.ndarray],
        r: np.ndarray,
        t: np.ndarray,
        a: np.ndarray,
        covs: np.ndarray,
    ) -> np.ndarray:
        """(M,) which fitted poses pass the chi-square gate in P + R against the prior (x, P)."""
        x, cov = prior
        heading = np.arctan2(r[:, 1, 0], r[:, 0, 0])
        gap = np.column_stack([t - x[:2], (heading - x[2] + math.pi) % (2 * math.pi) - math.pi])
        fit_cov = pose_covariances(heading, a, covs, self.params.map_sigma)
        info = np.linalg.inv(cov + fit_cov + 1e-9 * np.eye(3))
        return np.einsum("mi,mij,mj->m", gap, info, gap) < self.params.prior_gate_chi2

    def _build(
        self,
        ok: np.ndarray,
        fit: tuple[np.ndarray, ...],
        positions: np.ndarray,
        covs: np.ndarray,
        chosen: list[Observation],
        tried: int,
        survivors: int,
    ) -> Match:
        """The Match of the best combination among `ok`: certainty, then residual, then index."""
        r, t, obs_idx, lm_idx, total, cert = fit
        m = int(np.lexsort((np.arange(len(ok)), total, -cert, ~ok))[0])
        rot, used = r[m], [int(i) for i in obs_idx[m]]
        pose = np.array([t[m, 0], t[m, 1], math.atan2(rot[1, 0], rot[0, 0])])
        cov = pose_covariance(pose, positions[used], covs[used], self.params.map_sigma)
        return Match(
            pose,
            cov,
            tuple(self._names[int(j)] for j in lm_idx[m]),
            tuple(chosen[i] for i in used),
            float(cert[m]),
            float(total[m]),
            tried,
            survivors,
        )


def _combinations(
    candidates: list[list[tuple[int, float]]], size: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All (observation subset, one identity each, no identity twice) of a size.

    Returns observation indices (M, size), landmark indices (M, size), certainties (M,).
    """
    obs_rows, lm_rows, cert_rows = [], [], []
    for subset in itertools.combinations(range(len(candidates)), size):
        lists = [candidates[i] for i in subset]
        choice = np.array(list(itertools.product(*(range(len(c)) for c in lists)))).reshape(
            -1, size
        )
        ids = [np.array([c[0] for c in options]) for options in lists]
        probs = [np.array([c[1] for c in options]) for options in lists]
        lm = np.column_stack([ids[k][choice[:, k]] for k in range(size)])
        prob = np.column_stack([probs[k][choice[:, k]] for k in range(size)])
        ordered = np.sort(lm, axis=1)
        distinct = (np.diff(ordered, axis=1) != 0).all(axis=1)
        obs_rows.append(np.broadcast_to(subset, lm.shape)[distinct])
        lm_rows.append(lm[distinct])
        cert_rows.append(prob.reshape(-1, size).prod(axis=1)[distinct])
    if not obs_rows:
        return np.zeros((0, size), int), np.zeros((0, size), int), np.zeros(0)
    return np.concatenate(obs_rows), np.concatenate(lm_rows), np.concatenate(cert_rows)


def _canonical(obs: Observation) -> tuple[float, float, tuple[tuple[str, float], ...]]:
    return (round(obs.x, 9), round(obs.y, 9), tuple(sorted(obs.candidates)))
