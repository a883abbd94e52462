"""Colour models of the balls as hue-saturation histograms, and matching against them.

A yard gives each ball a mean OpenCV HSV colour and a spread. Its model is a 2-D hue x
saturation probability histogram of a (hue-wrapped) Gaussian. An observed ball's histogram p
is compared with each model q by sum(p q) / max(q) in [0, 1]: the mean, over the observed
pixels, of the model's density relative to its peak (1 for a ball of exactly the model's
colour, falling as a Gaussian of the colour distance). Unlike the Bhattacharyya coefficient it
does not punish a sharp observed histogram against a broad model. Brightness (value) is left
out because shading changes it across the ball.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .yard import ColorModel


@dataclass(frozen=True)
class HistogramParams:
    hue_bins: int = 45
    saturation_bins: int = 16
    # spread added in quadrature to each model's: pixel noise and render mismatch [hue, sat]
    extra_spread: tuple[float, float] = (2.0, 12.0)


def model_histogram(model: ColorModel, params: HistogramParams) -> np.ndarray:
    """(hue_bins, saturation_bins) float32 histogram summing to 1 of a colour model."""
    hue_centres = (np.arange(params.hue_bins) + 0.5) * 180.0 / params.hue_bins
    sat_centres = (np.arange(params.saturation_bins) + 0.5) * 256.0 / params.saturation_bins
    hue_sd = float(np.hypot(model.spread[0], params.extra_spread[0]))
    sat_sd = float(np.hypot(model.spread[1], params.extra_spread[1]))
    dh = (hue_centres - model.hsv[0] + 90.0) % 180.0 - 90.0  # hue is circular
    ds = sat_centres - model.hsv[1]
    grid = np.exp(-0.5 * (dh[:, None] / hue_sd) ** 2 - 0.5 * (ds[None, :] / sat_sd) ** 2)
    return (grid / grid.sum()).astype(np.float32)


def observed_histogram(hsv: np.ndarray, mask: np.ndarray, params: HistogramParams) -> np.ndarray:
    """Normalized hue x saturation histogram of the masked pixels of an HSV image patch."""
    pixels = hsv[mask > 0]
    shape = (params.hue_bins, params.saturation_bins)
    if not len(pixels):
        return np.zeros(shape, np.float32)
    hue = np.minimum(pixels[:, 0].astype(np.int32) * params.hue_bins // 180, shape[0] - 1)
    sat = pixels[:, 1].astype(np.int32) * params.saturation_bins // 256
    counts = np.bincount(hue * shape[1] + sat, minlength=shape[0] * shape[1])
    return (counts / len(pixels)).reshape(shape).astype(np.float32)


def similarities(observed: np.ndarray, models: np.ndarray) -> np.ndarray:
    """Similarity (K,) in [0, 1] of one histogram (H, S) to K model histograms (K, H, S)."""
    peaks = models.reshape(len(models), -1).max(axis=1)
    return (models * observed[None, :, :]).sum(axis=(1, 2)) / np.maximum(peaks, 1e-12)


def certainties(similarity: np.ndarray, sharpness: float, floor: float, keep: int) -> np.ndarray:
    """Candidate certainties (K,) summing to 1 (or all 0 when no model is above `floor`).

    Weights are similarity ** sharpness for models at least `floor` similar and at least the
    `keep`-th best; the rest get 0.
    """
    weights = np.where(similarity >= floor, similarity**sharpness, 0.0)
    if keep < len(weights):
        cutoff = np.sort(weights)[-keep]
        weights = np.where(weights >= cutoff, weights, 0.0)
    total = float(weights.sum())
    return weights / total if total > 0 else weights
