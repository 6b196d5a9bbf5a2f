"""The filter's per-particle work on a scan, in one pass over the particles.

Each particle refines its pose on its own map (`refine_pose`), weighs the scan
there (`log_likelihood`) and, where the scan cannot grow the maps, adds the scan
to its map (`integrate_scan`), before the next particle starts. Three passes over
the particles read each map where the beams end three times, and 50 maps of a
building are tens of MB: by the next pass those cells had left the cache. One pass
finds them in cache the second and third time (and, on two threads, the particles
spread over the threads once per scan, not three times).

Adding the scan before resampling gives the maps that adding it after gives:
resampling copies a parent's pose and map into the slots of the dead, so a copy's
scan is its parent's, added from the same pose into the same map.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain.grid import integrate_scan
from rlslam.domain.slam.scan_matcher import Beams, log_likelihood, refine_pose

_Floats = npt.NDArray[np.float64]


@nb.njit(cache=True, nogil=True, parallel=True)
def update_particles(
    maps: npt.NDArray[np.int8],
    origin: tuple[float, float, float],
    poses: _Floats,
    beams: Beams,
    threshold: int,
    refinement: tuple[int, int],
    likelihood: tuple[bool, int, float, float],
    scan: tuple[_Floats, _Floats, npt.NDArray[np.float32], float, int],
    updates: tuple[bool, int, int, int],
) -> _Floats:
    """Log-likelihood of the scan for each particle k (N,), after the work below.

    `origin` is (x [m], y [m], resolution [m]) of the maps (N, H, W), `beams` the
    matching beams (see `matching_beams`), `threshold` the occupancy threshold
    [int8 units]. `refinement` (window, iterations) refines poses[k] on maps[k] in
    place (0 iterations: none); `likelihood` (whether, window, sigma² [m²], no-hit
    penalty) weighs the beams from the refined pose (see `log_likelihood`; 0
    where it does not); `scan` (cos and sin of the beam angles, ranges [m], the
    longest free-space trace [m], free stride) and `updates` (whether, miss, hit,
    clamp [int8 units]) add the scan to maps[k] from there (see `integrate_scan`).

    Particles spread over numba's threads (`numba.set_num_threads`); each changes
    only its own pose and map and writes only its own entry, so the result does not
    depend on the thread count.
    """
    ox, oy, res = origin
    bx, by, ux, uy, nx, ny = beams
    window, iterations = refinement
    weigh, like_window, sigma2, no_hit = likelihood
    cos_a, sin_a, ranges, max_free_range, stride = scan
    integrate, miss, hit, clamp = updates
    n = poses.shape[0]
    out = np.zeros(n)
    for k in nb.prange(n):
        cells, pose = maps[k], poses[k]
        refine_pose(cells, ox, oy, res, pose, bx, by, ux, uy, nx, ny, threshold, window, iterations)
        if weigh:
            out[k] = log_likelihood(
                cells, ox, oy, res, pose, bx, by, ux, uy, threshold, like_window, sigma2, no_hit
            )
        if integrate:
            integrate_scan(
                cells, ox, oy, res, pose, cos_a, sin_a, ranges, max_free_range, miss, hit,
                clamp, None, stride,
            )  # fmt: skip
    return out
