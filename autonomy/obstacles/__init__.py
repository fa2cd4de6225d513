"""Obstacles (DESIGN 5.7): range-finder pings -> points -> clusters -> circles -> a map -> passages.

::

    RangeFrame + Estimate ──add_ping──> PingBuffer          (per ping: scalar appends)
                                            │ tick (vectorised)
                                            v
                     world points + sigma (points.py)
                                            │
                     single-linkage clusters (cluster.py, cKDTree)
                                            │
                     smallest enclosing circles (welzl.py, Welzl 1991), or fitted
                     (fit.py); a wall or non-convex rock: its parts, circles of
                     at most part_max_radius_m over a world grid (map.py)
                                            │
    ObstacleSighting ──add_sighting──> ObstacleMap (map.py) ──> CircleObstacle for the controller
      (a neighbour's OBSTACLE)              │                ──> ObstacleSighting to share
                                            │ version / MapUpdate
                                            v
                     passages along the path ahead (passage.py):
                     H1 + H2 - R1 - R2 - 2 d_s > 0, wide / thin / blocked

The vehicle loop calls :meth:`ObstacleMap.add_ping` per ping,
:meth:`ObstacleMap.tick` per tick (then :meth:`ObstacleMap.obstacles` and
:meth:`ObstacleMap.sightings_to_share`), :meth:`ObstacleMap.add_sighting` per
OBSTACLE message heard, and :func:`passages_along` when the automaton must
decide.  docs/obstacles.md tells the whole of it.
"""

from autonomy.obstacles.cluster import NOISE, cluster_points
from autonomy.obstacles.map import (
    MappedObstacle,
    MapUpdate,
    ObstacleMap,
    ObstacleMapConfig,
    ObstacleSighting,
    angular_coverage,
    combine_confidence,
    keep_clear_radius_m,
    one_round_obstacle,
)
from autonomy.obstacles.passage import (
    Passage,
    PassageGeometry,
    PassageWidth,
    PathRelation,
    classify_passage,
    passage_between,
    passage_criterion_m,
    passages_along,
)
from autonomy.obstacles.points import PingBuffer, WorldPoints, ping_points
from autonomy.obstacles.welzl import EnclosingCircle, circle_from_three, circle_from_two, smallest_enclosing_circle

__all__ = [
    "NOISE",
    "EnclosingCircle",
    "MapUpdate",
    "MappedObstacle",
    "ObstacleMap",
    "ObstacleMapConfig",
    "ObstacleSighting",
    "Passage",
    "PassageGeometry",
    "PassageWidth",
    "PathRelation",
    "PingBuffer",
    "WorldPoints",
    "angular_coverage",
    "circle_from_three",
    "circle_from_two",
    "classify_passage",
    "cluster_points",
    "combine_confidence",
    "keep_clear_radius_m",
    "one_round_obstacle",
    "passage_between",
    "passage_criterion_m",
    "passages_along",
    "ping_points",
    "smallest_enclosing_circle",
]
