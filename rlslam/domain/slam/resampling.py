"""Resampling of particles, with explicit copies so that no two particles share memory."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def effective_sample_size(weights: npt.NDArray[np.float64]) -> float:
    """N_eff = 1 / sum w² of normalised weights."""
    return float(1.0 / np.sum(weights**2))


def systematic_resample(
    weights: npt.NDArray[np.float64], rng: np.random.Generator
) -> npt.NDArray[np.int64]:
    """Low-variance resampling: parent index of each of the N new particles, sorted."""
    n = weights.shape[0]
    positions = (rng.random() + np.arange(n)) / n
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, positions, side="right").astype(np.int64)


def assign_slots(parents: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Reorder `parents` so that every surviving particle keeps its own slot.

    Returns `slot_parent` with slot_parent[k] the particle whose state slot k takes.
    A survivor p has slot_parent[p] == p, so only the slots of particles that died
    need a copy, and no copy reads a slot that another copy overwrites.
    """
    n = parents.shape[0]
    counts = np.bincount(parents, minlength=n)
    slot_parent = np.arange(n)
    dead = iter(np.flatnonzero(counts == 0))
    for p in np.flatnonzero(counts > 1):
        for _ in range(counts[p] - 1):
            slot_parent[next(dead)] = p
    return slot_parent


def copy_slots(array: npt.NDArray, slot_parent: npt.NDArray[np.int64]) -> None:
    """In place: array[k] = array[slot_parent[k]] for every slot that changes owner."""
    for k in np.flatnonzero(slot_parent != np.arange(slot_parent.shape[0])):
        array[k] = array[slot_parent[k]]
