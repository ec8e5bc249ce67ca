"""Neighbour search for large flocks: scipy's cKDTree against a uniform grid in numba.

Both find the k nearest other drones within a range; the flock is a horizontal layer
(1.5 m spacing on average, 1 m thick) as the spawn grid of ``large-1000``. Prints whether
both return the same neighbour sets and the CPU time per call (median of 7 blocks of 50
calls, the two alternating). Run: ``NUMBA_NUM_THREADS=1 python papers/scripts/neighbour_search.py``.
"""

from __future__ import annotations

import statistics
import time

import numba
import numpy as np
from scipy.spatial import cKDTree


def kdtree(pos: np.ndarray, k: int, rmax: float) -> np.ndarray:
    """k nearest others within rmax (-1 padded) by a k-d tree."""
    _, idx = cKDTree(pos).query(pos, k=k + 1, distance_upper_bound=rmax)
    idx = idx[:, 1:]
    return np.where(idx < pos.shape[0], idx, -1)


@numba.njit(cache=True)
def _grid(pos, k, rmax, cx, dims):  # pragma: no cover - compiled
    n = pos.shape[0]
    key = (cx[:, 0] * dims[1] + cx[:, 1]) * dims[2] + cx[:, 2]
    order = np.argsort(key)
    ncell = dims[0] * dims[1] * dims[2]
    start = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        start[key[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    out = np.full((n, k), -1, np.int64)
    best = np.full(k, np.inf)
    r2 = rmax * rmax
    for i in range(n):
        best[:] = np.inf
        for dx in range(-1, 2):
            x = cx[i, 0] + dx
            if x < 0 or x >= dims[0]:
                continue
            for dy in range(-1, 2):
                y = cx[i, 1] + dy
                if y < 0 or y >= dims[1]:
                    continue
                for dz in range(-1, 2):
                    z = cx[i, 2] + dz
                    if z < 0 or z >= dims[2]:
                        continue
                    c = (x * dims[1] + y) * dims[2] + z
                    for t in range(start[c], start[c + 1]):
                        j = order[t]
                        if j == i:
                            continue
                        d = 0.0
                        for a in range(3):
                            e = pos[j, a] - pos[i, a]
                            d += e * e
                        if d > r2 or d >= best[k - 1]:
                            continue
                        p = k - 1
                        while p > 0 and best[p - 1] > d:
                            best[p] = best[p - 1]
                            out[i, p] = out[i, p - 1]
                            p -= 1
                        best[p] = d
                        out[i, p] = j
    return out


def grid(pos: np.ndarray, k: int, rmax: float) -> np.ndarray:
    """k nearest others within rmax (-1 padded) from cells of side rmax (27 cells searched)."""
    cx = ((pos - pos.min(axis=0)) / rmax).astype(np.int64)
    return _grid(pos, k, rmax, cx, cx.max(axis=0) + 1)


def main() -> None:
    rng = np.random.default_rng(0)
    for n in (200, 1000):
        side = 1.5 * np.sqrt(n)
        pos = np.column_stack([rng.uniform(0, side, (n, 2)), rng.uniform(2.5, 3.5, n)])
        a, b = kdtree(pos, 10, 4.0), grid(pos, 10, 4.0)
        same = np.mean([set(x) == set(y) for x, y in zip(a, b, strict=True)])
        ms: dict[str, list[float]] = {"kdtree": [], "grid": []}
        for _ in range(7):
            for name, fn in (("kdtree", kdtree), ("grid", grid)):
                t0 = time.process_time()
                for _ in range(50):
                    fn(pos, 10, 4.0)
                ms[name].append((time.process_time() - t0) / 50 * 1e3)
        med = {name: statistics.median(v) for name, v in ms.items()}
        print(f"N={n}: same neighbour sets {same:.3f}; CPU ms per call, median: "
              f"kdtree {med['kdtree']:.3f}, grid {med['grid']:.3f}")


if __name__ == "__main__":
    main()
