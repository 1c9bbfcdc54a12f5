"""The way to a target: a polyline along the phantom's centreline, from in front of the entry
to the target, in PaCMag's (world) frame.

The centreline is a set of branches sampled from the phantom (`centreline.csv`); which
branch leads where is read from the samples themselves: consecutive samples of a branch are
joined, and each branch's first sample joins the nearest sample of the others (a daughter
starts at its fork), so an imported phantom's centreline routes as a shipped one's does.
The route is the shortest way through that graph from the entry to the sample nearest the
target, then straight to the target — which may lie off the centreline (the heart's B, C).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from twin.errors import TwinError
from twin.phantoms.part import PhantomPart

APPROACH = 25e-3  # m of straight route in front of the entry: the tip starts out there
MIN_STEP = 1e-9  # m: coincident samples (a fork's shared point) are merged
# m: a target this close to its nearest centreline sample takes the sample's place. Targets
# and centreline are stored to different precision (1e-6 and 1e-4 mm), and the stub left
# between them points anywhere: `Route.project` extends the last segment without end, so
# along a stub a tip far off the route could read as past the target.
SNAP = 0.1e-3


@dataclass(frozen=True)
class Route:
    """A polyline from its start to the target; arc length s along it, 0 at the start."""

    target: str
    points: np.ndarray  # (n, 3) m
    radius: np.ndarray  # (n,) m, the lumen's clearance at each point (inf in front of it)

    def __post_init__(self) -> None:
        steps = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        object.__setattr__(self, "_arcs", np.concatenate([[0.0], np.cumsum(steps)]))

    @property
    def arcs(self) -> np.ndarray:
        return self._arcs  # type: ignore[attr-defined]

    @property
    def length(self) -> float:
        return float(self.arcs[-1])

    @property
    def end(self) -> np.ndarray:
        return self.points[-1]

    def point_at(self, s: float) -> np.ndarray:
        """The point at arc s; beyond the ends, the end segments go on straight."""
        arcs, points = self.arcs, self.points
        k = int(np.clip(np.searchsorted(arcs, s) - 1, 0, len(arcs) - 2))
        u = (s - arcs[k]) / (arcs[k + 1] - arcs[k])
        if 0 < k < len(arcs) - 2:
            u = min(max(u, 0.0), 1.0)
        return points[k] + u * (points[k + 1] - points[k])

    def lumen_at(self, s: float) -> float:
        """The lumen's clearance at arc s (inf in front of the entry)."""
        return float(np.interp(s, self.arcs, self.radius))

    def tangent_at(self, s: float) -> np.ndarray:
        k = int(np.clip(np.searchsorted(self.arcs, s) - 1, 0, len(self.arcs) - 2))
        step = self.points[k + 1] - self.points[k]
        return step / np.linalg.norm(step)

    def project(self, point: np.ndarray) -> tuple[float, float]:
        """(s, distance): the arc of the route's point nearest `point`, and how far off it
        `point` is. The end segments extend beyond the ends, so a tip past the target has
        s > length (and one short of the start, s < 0)."""
        a, b = self.points[:-1], self.points[1:]
        step = b - a
        lengths2 = np.einsum("ij,ij->i", step, step)
        u = np.einsum("ij,ij->i", point - a, step) / lengths2
        low = np.zeros_like(u)
        high = np.ones_like(u)
        low[0], high[-1] = -np.inf, np.inf
        u = np.clip(u, low, high)
        nearest = a + u[:, None] * step
        distance = np.linalg.norm(point - nearest, axis=1)
        k = int(np.argmin(distance))
        return float(self.arcs[k] + u[k] * np.sqrt(lengths2[k])), float(distance[k])

    def progress(self, point: np.ndarray) -> float:
        """How far along the route (0 at the entry's approach, 1 at the target) `point` is."""
        return self.progress_at(self.project(point)[0])

    def progress_at(self, s: float) -> float:
        """The progress (0..1) of arc s."""
        return float(np.clip(s / self.length, 0.0, 1.0))


def route_to(part: PhantomPart, target: str) -> Route:
    """The route to `target` of the phantom `part` (placed in the world)."""
    phantom = part.phantom
    if target not in phantom.targets:
        known = ", ".join(sorted(phantom.targets)) or "none"
        raise TwinError(f"phantom '{phantom.name}' has no target '{target}' (it has: {known})")
    goal = phantom.targets[target]
    clearance = _clearance_at(phantom.centreline, phantom.radius, goal)
    if clearance < 0:
        raise TwinError(
            f"phantom '{phantom.name}': target '{target}' lies {-1e3 * clearance:.1f} mm outside "
            "its lumen — move it inside (phantom.toml [targets_mm])"
        )
    centreline = phantom.centreline
    path = _shortest_path(centreline, phantom.branch, phantom.entry_position, goal)
    points = centreline[path]
    radius = phantom.radius[path]
    if np.linalg.norm(goal - points[-1]) > SNAP:
        points = np.vstack([points, goal])
        radius = np.append(radius, clearance)
    else:
        points = np.vstack([points[:-1], goal])
        radius = np.append(radius[:-1], min(radius[-1], clearance))
    entry_axis = phantom.entry_rotation[:, 0]
    start = phantom.entry_position - APPROACH * entry_axis
    points = np.vstack([start, points])
    radius = np.concatenate([[np.inf], radius])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > MIN_STEP])
    return Route(target, part.world(points[keep]), radius[keep])


def _clearance_at(centreline: np.ndarray, radius: np.ndarray, point: np.ndarray) -> float:
    """The lumen's clearance left at a point off the centreline (its nearest sample's
    radius less the way off it)."""
    distance = np.linalg.norm(centreline - point, axis=1)
    k = int(np.argmin(distance))
    return float(radius[k] - distance[k])


def _shortest_path(
    centreline: np.ndarray, branch: np.ndarray, entry: np.ndarray, goal: np.ndarray
) -> np.ndarray:
    """Sample indices from the one nearest the entry to the one nearest the goal."""
    rows, cols = [], []
    for b in np.unique(branch):
        members = np.flatnonzero(branch == b)
        rows += members[:-1].tolist()
        cols += members[1:].tolist()
        others = np.flatnonzero(branch != b)
        if len(others):
            first = members[0]
            rows.append(first)
            cols.append(
                int(
                    others[
                        np.argmin(np.linalg.norm(centreline[others] - centreline[first], axis=1))
                    ]
                )
            )
    rows_a, cols_a = np.array(rows), np.array(cols)
    weights = np.linalg.norm(centreline[rows_a] - centreline[cols_a], axis=1) + MIN_STEP
    n = len(centreline)
    graph = coo_matrix((weights, (rows_a, cols_a)), shape=(n, n)).tocsr()
    start = int(np.argmin(np.linalg.norm(centreline - entry, axis=1)))
    end = int(np.argmin(np.linalg.norm(centreline - goal, axis=1)))
    _, predecessors = dijkstra(graph, directed=False, indices=start, return_predecessors=True)
    path = [end]
    while path[-1] != start:
        previous = int(predecessors[path[-1]])
        if previous < 0:
            raise TwinError("the phantom's centreline does not connect its entry to the target")
        path.append(previous)
    return np.array(path[::-1])
