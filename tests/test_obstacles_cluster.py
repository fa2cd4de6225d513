"""Single-linkage clustering of range-finder points."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autonomy.obstacles.cluster import NOISE, cluster_points
from bridge.errors import InputError


def disc(rng: np.random.Generator, center: tuple[float, float], radius: float, n: int) -> np.ndarray:
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, n))
    a = rng.uniform(0.0, 2.0 * math.pi, n)
    return np.column_stack((center[0] + r * np.cos(a), center[1] + r * np.sin(a)))


def test_two_discs_apart_are_two_clusters() -> None:
    rng = np.random.default_rng(11)
    a = disc(rng, (0.0, 0.0), 5.0, 200)
    b = disc(rng, (0.0, 20.0), 5.0, 200)  # 10 m between the discs' edges
    labels = cluster_points(np.concatenate([a, b]), link_distance_m=6.0)
    assert set(labels[:200]) == {0}
    assert set(labels[200:]) == {1}


def test_a_noisy_ring_is_one_cluster() -> None:
    rng = np.random.default_rng(12)
    a = rng.uniform(0.0, 2.0 * math.pi, 150)
    r = 20.0 + rng.normal(0.0, 0.3, 150)
    ring = np.column_stack((300.0 + r * np.cos(a), 38.0 + r * np.sin(a)))
    labels = cluster_points(ring, link_distance_m=6.0, min_points=5)
    assert np.all(labels == 0)


def test_small_clusters_are_noise_and_labels_follow_first_points() -> None:
    pts = np.array([[100.0, 0.0], [0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [50.0, 0.0], [50.5, 0.0], [51.0, 0.0]])
    labels = cluster_points(pts, link_distance_m=1.0, min_points=2)
    assert labels.tolist() == [NOISE, 0, 0, 0, 1, 1, 1]


def test_the_threshold_is_a_chain_not_a_diameter() -> None:
    pts = np.column_stack((np.arange(0.0, 100.0, 5.0), np.zeros(20)))  # 5 m steps, 95 m long
    assert np.all(cluster_points(pts, link_distance_m=5.5) == 0)
    assert len(set(cluster_points(pts, link_distance_m=4.5).tolist())) == 20


def test_no_points_no_labels() -> None:
    labels = cluster_points(np.empty((0, 2)), link_distance_m=6.0)
    assert labels.shape == (0,)


@pytest.mark.parametrize(
    ("points", "link", "min_points", "match"),
    [
        (np.zeros((4, 3)), 6.0, 1, r"\(N, 2\)"),
        (np.array([[0.0, math.inf]]), 6.0, 1, "finite"),
        (np.zeros((4, 2)), 0.0, 1, "link_distance_m > 0"),
        (np.zeros((4, 2)), 6.0, 0, "min_points >= 1"),
    ],
)
def test_bad_input_is_an_input_error(points: np.ndarray, link: float, min_points: int, match: str) -> None:
    with pytest.raises(InputError, match=match):
        cluster_points(points, link_distance_m=link, min_points=min_points)


def test_small_pools_label_as_the_kd_tree_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """Up to SMALL_N points the brute-force path runs; it gives the labels the tree and csgraph give."""
    from autonomy.obstacles import cluster

    rng = np.random.default_rng(13)
    pools = [rng.uniform(0.0, 30.0, size=(n, 2)) for n in range(1, cluster.SMALL_N + 1) for _ in range(20)]
    pools.append(np.array([[0.0, 0.0], [6.0, 0.0], [12.0, 0.0], [30.0, 0.0]]))  # gaps exactly at the threshold
    small = [cluster_points(p, link_distance_m=6.0, min_points=2) for p in pools]
    monkeypatch.setattr(cluster, "SMALL_N", 0)
    for p, labels in zip(pools, small, strict=True):
        assert np.array_equal(labels, cluster_points(p, link_distance_m=6.0, min_points=2))
