"""
Planning a path through the map
===============================

A map of surfaces says where things are; a planner also needs to know where the camera
saw *through*. Each frame of the built-in synthetic room adds its surfaces to one
:class:`~sklearn_ihgmm.GaussianMixtureMap` and the free space in front of them
(:func:`~sklearn_ihgmm.maps.free_space.free_space_gaussians`) to another; a
:class:`~sklearn_ihgmm.maps.occupancy.GaussianOccupancy` of both answers whether a
point is free, occupied or unknown. A plain grid A* at the camera's height then links
free cells whose straight segment ``segment_is_free`` accepts (unknown counts as not
free), and the path is checked by brute-force sampling of ``occupancy`` every
centimetre.
"""

import heapq

import matplotlib.pyplot as plt
import numpy as np

from sklearn_ihgmm import GaussianMixtureMap
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.maps.free_space import free_space_gaussians
from sklearn_ihgmm.maps.occupancy import GaussianOccupancy
from sklearn_ihgmm.plotting import occupancy_slice, plot_occupancy_slice

seq = make_depth_sequence(12, width=160, height=120, seed=0, fps=3.0)
cam = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale)
surfaces = GaussianMixtureMap(intrinsics=cam)
free = GaussianMixtureMap(merge="nearest", merge_threshold=0.97)
for depth, pose in zip(seq.depth, seq.poses):
    surfaces.add(depth, pose=pose)
    free.add_components(*free_space_gaussians(depth, cam, pose=pose, stride=2, tile=20))
occ = GaussianOccupancy(
    np.r_[surfaces.masses_, free.masses_],
    np.r_[surfaces.means_, free.means_],
    np.r_[surfaces.covariances_, free.covariances_],
    np.r_[np.zeros(surfaces.n_components_, bool), np.ones(free.n_components_, bool)],
)
print(f"{surfaces.n_components_} surface and {free.n_components_} free-space components")

# %%
# A grid A* on the slice at the cameras' mean height: 8-connected free cells, an edge
# only where the straight segment between the two cell centres is free.
z = float(seq.poses[:, 2, 3].mean())
res = 0.1
xy = seq.poses[:, :2, 3]
lower, upper = xy.min(0) - 2.0, xy.max(0) + 2.0
labels = occupancy_slice(occ, z, lower, upper, resolution=res)


def centre(cell):
    i, j = cell
    return np.array([lower[0] + (j + 0.5) * res, lower[1] + (i + 0.5) * res, z])


def astar(start, goal):
    steps = [(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj]
    best, came, queue = {start: 0.0}, {}, [(0.0, start)]
    while queue:
        _, cell = heapq.heappop(queue)
        if cell == goal:
            path = [cell]
            while cell in came:
                cell = came[cell]
                path.append(cell)
            return path[::-1]
        near = [(cell[0] + di, cell[1] + dj) for di, dj in steps]
        near = [
            c for c in near
            if 0 <= c[0] < labels.shape[0] and 0 <= c[1] < labels.shape[1] and labels[c] == 0
        ]  # fmt: skip
        if not near:
            continue
        ends = np.array([centre(c) for c in near])
        ok = occ.segment_is_free(np.repeat(centre(cell)[None], len(near), axis=0), ends)
        for c, edge_free in zip(near, ok):
            cost = best[cell] + res * np.hypot(c[0] - cell[0], c[1] - cell[1])
            if edge_free and cost < best.get(c, np.inf):
                best[c], came[c] = cost, cell
                heapq.heappush(queue, (cost + np.linalg.norm(centre(c) - centre(goal)), c))
    return None


free_cells = np.argwhere(labels == 0)
cells_xy = lower + (free_cells[:, ::-1] + 0.5) * res
start = tuple(free_cells[np.argmin(np.linalg.norm(cells_xy - xy[0], axis=1))])  # first camera
distance = np.linalg.norm(free_cells - np.array(start), axis=1)
path = None
for goal in free_cells[np.argsort(distance)[::-1][:: max(1, len(free_cells) // 40)]]:
    path = astar(start, tuple(goal))  # the farthest reachable free cell we try
    if path is not None:
        break
points = np.array([centre(c) for c in path])
print(f"path of {len(path)} cells, {np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)):.2f} m")

# %%
# Brute force: the occupancy every centimetre along every segment of the path.
samples = np.vstack(
    [a + np.linspace(0, 1, int(np.ceil(np.linalg.norm(b - a) / 0.01)) + 1)[:, None] * (b - a)
     for a, b in zip(points[:-1], points[1:])]
)  # fmt: skip
p = occ.occupancy(samples)
print(f"{len(samples)} samples along the path, largest occupancy {p.max():.3f}")
assert np.all(p < 0.2), "the planned path crosses a point that is not free"

fig = plot_occupancy_slice(occ, z, lower, upper, resolution=res)
ax = fig.axes[0]
ax.plot(points[:, 0], points[:, 1], "-", color="tab:orange", lw=2, label="planned path")
ax.plot(xy[:, 0], xy[:, 1], "r.", ms=4, label="camera positions")
ax.legend(loc="upper right", fontsize="small")
plt.show()
