"""Reference solvers and problem generators shared by tests and benchmarks.

The references (scikit-fmm, scipy) are the ``bench`` extra; they are imported
only when called.
"""

from __future__ import annotations

import numpy as np


def skfmm_distance(free: np.ndarray, sources: np.ndarray, cell_size: float) -> np.ndarray:
    """scikit-fmm first-order distance with exact-zero seeds, +inf off-reach.

    Args:
      free: bool[H, W] navigable mask; sources: bool[H, W] zero cells.
      cell_size: metres per cell.

    Returns:
      float64[H, W] distance in metres, +inf at blocked or unreachable cells.
    """
    import skfmm

    phi = np.ones(free.shape)
    phi[sources & free] = 0.0
    masked = np.ma.MaskedArray(phi, mask=~free)
    dist = skfmm.distance(masked, dx=cell_size, order=1)
    out = np.full(free.shape, np.inf)
    reached = ~np.ma.getmaskarray(dist)
    out[reached] = np.asarray(dist)[reached]
    return out


def scipy_dijkstra(weights: np.ndarray, valid: np.ndarray, source: int) -> np.ndarray:
    """scipy.sparse.csgraph Dijkstra on the valid subgraph; +inf off-reach.

    Args:
      weights: float[N, N], +inf = no edge (zeros are real edges).
      valid: bool[N]; source: int.

    Returns:
      float64[N] distances (+inf for unreachable and invalid nodes).
    """
    from scipy.sparse.csgraph import csgraph_from_dense, dijkstra

    keep = np.flatnonzero(valid)
    out = np.full(weights.shape[0], np.inf)
    if source not in set(keep.tolist()):
        return out
    sub = np.asarray(weights, np.float64)[np.ix_(keep, keep)]
    graph = csgraph_from_dense(sub, null_value=np.inf)
    src = int(np.flatnonzero(keep == source)[0])
    out[keep] = dijkstra(graph, directed=True, indices=src)
    return out


def random_obstacles(shape: tuple[int, int], density: float, seed: int) -> np.ndarray:
    """bool[H, W] free mask with obstacle cells (and small blobs) at ``density``."""
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < density * 0.5
    # Grow half of the obstacles into 2x2 blobs so walls are not all pinholes.
    blobs = rng.random(shape) < density * 0.15
    blobs[1:, :] |= blobs[:-1, :]
    blobs[:, 1:] |= blobs[:, :-1]
    return ~(blocked | blobs)


def maze(cells: int, corridor: int, seed: int) -> np.ndarray:
    """bool free mask of a perfect maze (a spanning tree of corridors).

    Every free cell is reachable and the longest geodesic is many times the
    grid side, which makes it the worst case for iteration budgets.

    Args:
      cells: maze cells per side; corridor: grid cells per maze cell and wall.

    Returns:
      bool[(2 * cells + 1) * corridor] ** 2 free mask.
    """
    rng = np.random.default_rng(seed)
    free = np.zeros((2 * cells + 1, 2 * cells + 1), bool)
    seen = np.zeros((cells, cells), bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    free[1, 1] = True
    while stack:
        x, y = stack[-1]
        options = [
            (x + dx, y + dy)
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= x + dx < cells and 0 <= y + dy < cells and not seen[x + dx, y + dy]
        ]
        if not options:
            stack.pop()
            continue
        nx, ny = options[rng.integers(len(options))]
        seen[nx, ny] = True
        free[2 * nx + 1, 2 * ny + 1] = True
        free[x + nx + 1, y + ny + 1] = True
        stack.append((nx, ny))
    return np.kron(free, np.ones((corridor, corridor), bool))


def rooms_grid(side: int, rooms: int, seed: int) -> np.ndarray:
    """bool[side, side] free mask of a house-like grid: walls with doorways.

    A recursive split into about ``rooms`` rooms; each wall gets one doorway
    of 16 cells, so the grid is connected.
    """
    rng = np.random.default_rng(seed)
    free = np.ones((side, side), bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    boxes = [(1, 1, side - 1, side - 1)]
    while len(boxes) < rooms:
        boxes.sort(key=lambda b: (b[2] - b[0]) * (b[3] - b[1]))
        r0, c0, r1, c1 = boxes.pop()
        door = 16
        if (r1 - r0) >= (c1 - c0):
            cut = int(rng.integers(r0 + (r1 - r0) // 3, r0 + 2 * (r1 - r0) // 3))
            free[cut : cut + 3, c0:c1] = False
            d = int(rng.integers(c0, max(c0 + 1, c1 - door)))
            free[cut : cut + 3, d : d + door] = True
            boxes += [(r0, c0, cut, c1), (cut + 3, c0, r1, c1)]
        else:
            cut = int(rng.integers(c0 + (c1 - c0) // 3, c0 + 2 * (c1 - c0) // 3))
            free[r0:r1, cut : cut + 3] = False
            d = int(rng.integers(r0, max(r0 + 1, r1 - door)))
            free[d : d + door, cut : cut + 3] = True
            boxes += [(r0, c0, r1, cut), (r0, cut + 3, r1, c1)]
    return free


def random_graph(n: int, n_valid: int, density: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A padded directed graph: (weights float32[n, n] with +inf = no edge, valid).

    Asymmetric weights in [0, 2) including exact zeros and self-loops; padding
    nodes (the last ``n - n_valid``) carry random edges too, which a correct
    kernel must ignore.
    """
    rng = np.random.default_rng(seed)
    w = rng.random((n, n)).astype(np.float32) * 2.0
    w[rng.random((n, n)) < 0.05] = 0.0
    w[rng.random((n, n)) >= density] = np.inf
    valid = np.zeros(n, bool)
    valid[:n_valid] = True
    return w, valid


def geometric_graph(n: int, n_valid: int, seed: int, link_m: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """An OVG-like padded graph: nodes about 1 m apart, edges up to ``link_m``.

    Nodes are uniform in a square of area ``n_valid`` m^2; undirected edges of
    Euclidean length join nodes closer than ``link_m``.

    Returns:
      (weights float32[n, n] with +inf = no edge, valid bool[n]).
    """
    rng = np.random.default_rng(seed)
    side = np.sqrt(n_valid)
    pos = rng.random((n, 2)) * side
    d = np.linalg.norm(pos[:, None] - pos[None, :], axis=-1).astype(np.float32)
    w = np.where((d < link_m) & ~np.eye(n, dtype=bool), d, np.inf).astype(np.float32)
    valid = np.arange(n) < n_valid
    return w, valid


def tiny_house_poses(houses: int, per_house: int, max_boxes: int = 96) -> tuple[list, list]:
    """(scenes, poses): ``per_house`` navigable cells drawn in each of the
    first ``houses`` tiny validation houses (each house's seed draws them),
    with random headings; for each pose its house's ``RenderScene`` (stack
    them for a batch) and (x m, y m, heading rad)."""
    from ovgjax.scene import PRESETS, generate_house, house_seeds, rasterise, scene_arrays
    from ovgjax.sim.render import render_scene

    preset = PRESETS["tiny"]
    scenes, poses = [], []
    for seed in house_seeds(preset, "val")[:houses]:
        house = generate_house(seed, preset.house)
        grids = rasterise(house)
        scene = render_scene(scene_arrays(house, max_boxes))
        cells = np.argwhere(grids.navigable)
        rng = np.random.default_rng(seed)
        for c in rng.choice(len(cells), per_house, replace=False):
            scenes.append(scene)
            poses.append((*grids.transform.cell_to_world(cells[c]), rng.uniform(-np.pi, np.pi)))
    return scenes, poses


def walled_room(x0: float, y0: float, x1: float, y1: float, wall_material: int, floor_material: int, first_id: int = 1):
    """The boxes of an empty rectangular room [x0, x1] x [y0, y1] (m): four
    walls 0.1 m thick just outside it, 2.5 m high, and its floor; instance
    ids ``first_id`` on (walls first), room 0. Constructed houses for tests."""
    from ovgjax.scene.house import Box
    from ovgjax.scene.vocab import vocab

    v = vocab()
    hz, cx, cy, hx, hy = 1.25, (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
    walls = [((x0 - 0.05, cy), (0.05, hy)), ((x1 + 0.05, cy), (0.05, hy)), ((cx, y0 - 0.05), (hx, 0.05))]
    walls.append(((cx, y1 + 0.05), (hx, 0.05)))
    boxes = [
        Box((x, y, hz), (a, b, hz), 0.0, v.wall_id, wall_material, first_id + i, 0)
        for i, ((x, y), (a, b)) in enumerate(walls)
    ]
    boxes.append(Box((cx, cy, -0.025), (hx, hy, 0.025), 0.0, v.floor_id, floor_material, first_id + 4, 0))
    return boxes
