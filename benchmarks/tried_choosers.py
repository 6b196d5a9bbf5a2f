"""Tried in session 14 and dropped: frontier target choices by view gain, by tour, and approach cells of least path cost (see docs/map-aware.md). Kept at one commit for its JSON; not part of the benchmarks."""

from __future__ import annotations

import math
import sys
from concurrent.futures import ProcessPoolExecutor

import msgspec
import numba as nb
import numpy as np

sys.path.insert(0, "/work/main/benchmarks")
from frontier_weights import cases  # noqa: E402

from rlslam.apps.eval import EvalConfig, run_episode  # noqa: E402
from rlslam.domain.frontier import FrontierConfig, FrontierPlanner  # noqa: E402
from rlslam.domain.frontier_search import _sees  # noqa: E402


@nb.njit(cache=True)
def visible_unknown(free, unknown, r0, c0, radius, rays):
    h, w = free.shape
    seen = np.zeros((h, w), np.bool_)
    count = 0
    for k in range(rays):
        a = 2.0 * math.pi * k / rays
        dr, dc = math.sin(a), math.cos(a)
        for s in range(1, 2 * radius + 1):
            t = 0.5 * s
            r = int(math.floor(r0 + 0.5 + t * dr))
            c = int(math.floor(c0 + 0.5 + t * dc))
            if r < 0 or c < 0 or r >= h or c >= w:
                break
            if not free[r, c] and not unknown[r, c]:
                break
            if unknown[r, c] and not seen[r, c]:
                seen[r, c] = True
                count += 1
    return count


class ViewGain:
    def __init__(self, w_dist, w_gain, mode):
        self.w_dist, self.w_gain, self.mode = w_dist, w_gain, mode

    def reset(self):
        pass

    def choose(self, frontiers, costmap, pose):
        radius = round(4.0 / costmap.resolution)
        area = costmap.resolution**2
        best, best_cost = 0, math.inf
        for i, f in enumerate(frontiers):
            g = visible_unknown(costmap.free, costmap.unknown, int(f.goal[0]), int(f.goal[1]), radius, 360) * area
            size = len(f.cells) * costmap.resolution
            if self.mode == "lin":
                cost = self.w_dist * f.distance - self.w_gain * g
            elif self.mode == "mix":
                cost = f.distance - 2.0 * size - self.w_gain * g
            else:  # ratio utility
                cost = -g * math.exp(-self.w_dist * f.distance)
            if cost < best_cost:
                best, best_cost = i, cost
        return best


class Tour:
    """First stop of the shortest open tour from the robot through all candidates."""

    def __init__(self, k, w_size):
        self.k, self.w_size = int(k), w_size

    def reset(self):
        pass

    def choose(self, frontiers, costmap, pose):
        from itertools import permutations
        from rlslam.domain.planning import distance_field
        cand = list(range(min(len(frontiers), self.k)))
        if len(cand) == 1:
            return 0
        goals = [frontiers[i].goal for i in cand]
        d0 = np.array([frontiers[i].distance for i in cand])
        m = np.zeros((len(cand), len(cand)))
        for a, g in enumerate(goals):
            dist, _ = distance_field(costmap, g)
            for b, h in enumerate(goals):
                m[a, b] = dist[h[0], h[1]]
        m[~np.isfinite(m)] = 1e3
        best, best_cost = 0, math.inf
        n = len(cand)
        if n <= 7:
            for perm in permutations(range(n)):
                c = d0[perm[0]] + sum(m[perm[j], perm[j + 1]] for j in range(n - 1))
                if c < best_cost:
                    best, best_cost = perm[0], c
        else:
            for first in range(n):
                left = set(range(n)) - {first}
                c, cur = d0[first], first
                while left:
                    nxt = min(left, key=lambda j: m[cur, j])
                    c += m[cur, nxt]; cur = nxt; left.remove(nxt)
                if c < best_cost:
                    best, best_cost = first, c
        return cand[best]


@nb.njit(cache=True)
def approach_cheapest(labels, n, free, unknown, traversable, dist, radius_cells):
    """As frontier_search._approach, but the seeing cell of least dist within the wave."""
    h, w = labels.shape
    origin = np.full((h, w), -1, np.int64)
    depth = np.full((h, w), -1, np.int64)
    queue = np.empty(h * w, np.int64)
    tail = 0
    for r in range(h):
        for c in range(w):
            if labels[r, c]:
                depth[r, c] = 0
                origin[r, c] = r * w + c
                queue[tail] = r * w + c
                tail += 1
    head = 0
    while head < tail:
        idx = queue[head]
        head += 1
        r, c = idx // w, idx % w
        if depth[r, c] >= radius_cells:
            continue
        for rr in range(max(r - 1, 0), min(r + 2, h)):
            for cc in range(max(c - 1, 0), min(c + 2, w)):
                if free[rr, cc] and depth[rr, cc] < 0:
                    depth[rr, cc] = depth[r, c] + 1
                    origin[rr, cc] = origin[r, c]
                    queue[tail] = rr * w + cc
                    tail += 1
    seeing = np.full(n + 1, -1, np.int64)
    nearest = np.full(n + 1, -1, np.int64)
    for k in range(tail):
        idx = queue[k]
        d = dist.flat[idx]
        if d == np.inf or not traversable.flat[idx]:
            continue
        o = origin.flat[idx]
        lab = labels.flat[o]
        b = nearest[lab]
        if b < 0 or (depth.flat[idx] == depth.flat[b] and d < dist.flat[b]):
            nearest[lab] = idx
        b = seeing[lab]
        if b >= 0 and d >= dist.flat[b]:
            continue
        r, c = idx // w, idx % w
        fr, fc = o // w, o % w
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            ur, uc = fr + dr, fc + dc
            if unknown[ur, uc] and _sees(free, r, c, ur, uc):
                seeing[lab] = idx
                break
    for lab in range(n + 1):
        if seeing[lab] < 0:
            seeing[lab] = nearest[lab]
    return seeing


def run(args):
    spec, idx, seed, n, first = args
    todo = cases(n, seed, [], first)
    world, start, s = todo[idx]
    if spec.startswith("view:"):
        import rlslam.domain.frontier_search as fs
        fs._approach = approach_cheapest
        _, r, d, g = spec.split(":")
        planner = FrontierPlanner(FrontierConfig(distance_scale=float(d), gain_scale=float(g), goal_radius=float(r)))
    elif spec.startswith("fr:"):
        d, g = map(float, spec[3:].split(","))
        planner = FrontierPlanner(FrontierConfig(distance_scale=d, gain_scale=g))
    elif spec.startswith("tour:"):
        _, k, w = spec.split(":")
        d = FrontierConfig(distance_scale=1.0, gain_scale=2.0)
        planner = FrontierPlanner(d, chooser=Tour(k, float(w)))
    else:
        mode, a, b = spec.split(":")
        planner = FrontierPlanner(chooser=ViewGain(float(a), float(b), mode))
    config = EvalConfig(planner="frontier", world=world.name, slam="ground-truth")
    report, _ = run_episode(world, world.start(start), planner, config, s)
    r = msgstruct = msgspec.structs.asdict(report)
    return spec, idx, r["path_length_m"], r["completed"], r["collisions"]


if __name__ == "__main__":
    seed, n, first = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    specs = sys.argv[4:]
    ncases = len(cases(n, seed, [], first))
    jobs = [(sp, i, seed, n, first) for sp in specs for i in range(ncases)]
    res = {}
    with ProcessPoolExecutor(2) as ex:
        for sp, i, p, c, col in ex.map(run, jobs):
            res.setdefault(sp, {})[i] = (p, c, col)
    import json, os, platform
    out = {"note": "session 14 scratch experiment (benchmarks/tried_choosers.py at the commit that adds this file): "
           "frontier target choice by visible unknown area (lin/ratio), by the first stop of the shortest open tour "
           "(tour:K), and approach cells of least path cost within goal_radius (view:R:D:G); ground truth, raster sim, "
           "generated apartments seed %d, indices %d..%d, first and last room" % (seed, first, first + n - 1),
           "cpu": platform.processor() or platform.machine(),
           "runs": {sp: [dict(zip(("path_m", "completed", "collisions"), res[sp][i])) for i in range(ncases)] for sp in specs}}
    base = res[specs[0]]
    for sp in specs:
        r = res[sp]
        paths = np.array([r[i][0] for i in range(ncases)])
        bp = np.array([base[i][0] for i in range(ncases)])
        comp = sum(r[i][1] for i in range(ncases))
        col = sum(r[i][2] for i in range(ncases))
        print(f"{sp:>16} mean {paths.mean():6.2f}  x{paths.mean() / bp.mean():.3f}  "
              f"median ratio {np.median(paths / bp):.3f}  completed {comp}/{ncases} coll {col}", flush=True)
        out.setdefault("summary", {})[sp] = {"path_m_mean": paths.mean(), "vs_first": paths.mean() / bp.mean(),
            "case_ratio_median": float(np.median(paths / bp)), "completed": comp, "collisions": col}
    json.dump(out, open(os.environ["OUT"], "w"), indent=1)
