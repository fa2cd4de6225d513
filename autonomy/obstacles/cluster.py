"""Clustering of range-finder points into obstacles: single linkage at a distance threshold.

Two points belong to the same obstacle when a chain of points joins them
with every link shorter than ``link_distance_m`` (single linkage, cut at
that height; equivalently DBSCAN with ``eps = link_distance_m`` and
``min_samples = 1``, so every point is a core point and nothing is noise
before the size filter).  Clusters with fewer than ``min_points`` points are
labelled noise (-1): a lone return is more often a fish or a bubble than a
rock.

Implementation: all pairs closer than the threshold come from
``scipy.spatial.cKDTree.query_pairs`` (``O(n log n)`` for points that are
sparse at that scale) and the clusters are the connected components of that
graph (``scipy.sparse.csgraph.connected_components``): no Python loop over
points.  The map clusters a pool of a few points at a time (2-6 on
paper-fig6), where building the tree and the sparse graph costs a hundred
times the arithmetic: up to :data:`SMALL_N` points the same pairs (squared
distance <= the threshold squared, as the tree compares) are found by brute
force and the components by a search from the lowest unvisited point, so the
labels are the same.

Choosing the threshold.  It must exceed the spacing of consecutive returns
on one surface, ``r * omega / f`` for a beam sweeping at ``omega`` rad/s and
pinging at ``f`` Hz (60 m x 90 deg/s / 20 Hz = 4.7 m at full range), or one
rock splits into several; and it must stay below the narrowest gap worth
telling apart, ``2 d_s`` plus a vehicle's margin (9 m for d_s = 4 m), or
two rocks merge and a thin passage reads as blocked.  6 m sits between.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from bridge.errors import InputError

__all__ = ["NOISE", "cluster_points"]

NOISE = -1
"""Label of points in clusters smaller than ``min_points``."""

IntArray = NDArray[np.intp]

SMALL_N = 32
"""Up to this many points, pairs and components are found in plain Python (see the module docstring)."""


def cluster_points(points_ne_m: ArrayLike, link_distance_m: float, min_points: int = 1) -> IntArray:
    """Single-linkage cluster labels of ``(N, 2)`` points.

    Args:
        points_ne_m: ``(N, 2)`` world-frame points ``(north, east)`` [m], N >= 0.
        link_distance_m: the largest gap [m] bridged inside one cluster, > 0.
        min_points: clusters with fewer points are labelled :data:`NOISE`.

    Returns:
        ``(N,)`` labels: ``0 .. K-1`` numbered in order of each cluster's
        first point, or :data:`NOISE`.
    """
    pts = np.asarray(points_ne_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"cluster_points: expected an (N, 2) array of points, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError("cluster_points: expected finite coordinates, got NaN or inf")
    if not (math.isfinite(link_distance_m) and link_distance_m > 0.0):
        raise InputError(f"cluster_points: expected link_distance_m > 0, got {link_distance_m!r}")
    if min_points < 1:
        raise InputError(f"cluster_points: expected min_points >= 1, got {min_points!r}")
    n = pts.shape[0]
    if n == 0:
        return np.empty(0, dtype=np.intp)
    if n <= SMALL_N:
        labels = _components_small(pts.tolist(), link_distance_m)
    else:
        pairs = cKDTree(pts).query_pairs(r=link_distance_m, output_type="ndarray")
        graph = coo_matrix((np.ones(pairs.shape[0], dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        # Components are numbered by a search from the lowest unvisited node, so
        # in order of each one's first point already.
        _, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    keep = sizes >= min_points
    renumber = np.cumsum(keep) - 1
    out: IntArray = np.where(keep[labels], renumber[labels], NOISE).astype(np.intp)
    return out


def _components_small(points_ne_m: list[list[float]], link_distance_m: float) -> IntArray:
    """Connected-component labels of the points' link graph (gap <= ``link_distance_m`` [m]), brute force.

    Numbered as ``connected_components`` numbers them: a search from the
    lowest unlabelled point, so in order of each component's first point.
    """
    n = len(points_ne_m)
    limit_m2 = link_distance_m * link_distance_m
    labels = [-1] * n
    count = 0
    for seed in range(n):
        if labels[seed] >= 0:
            continue
        labels[seed] = count
        stack = [seed]
        while stack:
            i = stack.pop()
            xi, yi = points_ne_m[i]
            for j in range(n):
                if labels[j] < 0:
                    dx, dy = xi - points_ne_m[j][0], yi - points_ne_m[j][1]
                    if dx * dx + dy * dy <= limit_m2:
                        labels[j] = count
                        stack.append(j)
        count += 1
    return np.array(labels, dtype=np.intp)
