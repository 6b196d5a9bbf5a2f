"""Resampling of particles, with explicit copies so that no two particles share memory."""

from __future__ import annotations

import numba as nb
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


@nb.njit(cache=True, nogil=True, parallel=True)
def copy_map_slots(
    maps: npt.NDArray[np.int8], slot_parent: npt.NDArray[np.int64], box: tuple[int, int, int, int]
) -> None:
    """`copy_slots` of the maps (N, H, W), only their rows r0:r1 and columns c0:c1
    (box = (r0, r1, c0, c1)): the slots spread over numba's threads, as no copy reads
    a slot that another writes (`assign_slots`). Tens of megabytes on a building's
    maps, so a second thread shortens it."""
    r0, r1, c0, c1 = box
    for k in nb.prange(slot_parent.shape[0]):
        p = slot_parent[k]
        if p != k:
            maps[k, r0:r1, c0:c1] = maps[p, r0:r1, c0:c1]
