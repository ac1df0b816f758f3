"""Procedural multi-room houses, fully determined by a seed (host, numpy).

A house is built in four steps:

1. **Floor plan** by recursive partition: a rectangle of about 6 x 6 m to
   20 x 20 m is split along its longer side until it holds the chosen number
   of rooms (3-12 by default); no room side is shorter than ``min_room_m``.
2. **Room types**: the required types (living room, kitchen, bathroom,
   bedroom) go to the largest, next, smallest and next rooms; the rest are
   drawn by the ``extra_room_weight`` of ``data/house_priors.json``. Floor and
   wall materials come from each type's palette.
3. **Doors**: a random spanning tree of the rooms that share at least
   ``min_shared_m`` of wall, plus extra doors, so every room is reachable.
   Each room has its own wall boxes (half the wall thickness), cut at doors.
4. **Objects**: per room, counts with the room type's means (Bernoulli up to a
   mean of 1, then 1 + Poisson); each
   instance is moved with probability ``atypical_share`` to a room whose type
   does not favour it. Objects are placed against walls, freely, on top of a
   supporting object, or on a wall above the agent, and an object is rejected
   if it would cut a door off or leave itself out of reach (farther than the
   success distance from every navigable cell of the room's doors).

The result holds boxes (centre, half-sizes, yaw, class, material, instance)
that the simulator, the rasteriser and the viewers share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ovgjax.config import AGENT, EPISODE, GOAL_CATEGORIES, GRID
from ovgjax.data import load_table
from ovgjax.geometry import rotate
from ovgjax.scene import raster
from ovgjax.scene.vocab import ROOM_TYPES, vocab


@dataclass(frozen=True)
class HouseConfig:
    """Static settings of the house generator.

    Attributes:
      min_rooms, max_rooms: number of rooms drawn uniformly in this range.
      min_side_m, max_side_m: clip of the house's width and depth.
      room_area_m2: range of the mean room area used to size the house.
      min_room_m: shortest allowed room side.
      min_shared_m: shortest shared wall that can carry a door.
      door_width_m: range of door widths.
      extra_door_prob: chance of a door on a shared wall outside the tree.
      wall_thickness_m: total interior wall thickness (two room-owned halves).
      wall_height_m: height of walls (and of the ceilings on top of them).
      ceiling_material: material of every ceiling.
      atypical_share: chance that an object instance goes to a room whose type
        does not favour it.
      goal_room_share: a goal category's instances stay in at most this share
        of the house's rooms (at least one room), the rooms kept drawn
        uniformly among those holding it, so the room types keep their
        shares; 1 keeps them all. It keeps goals as rare in large houses as
        in MP3D's, where instances do not grow with the rooms.
      max_per_class: cap of one class's instances in one room.
      place_tries: random positions tried per object before it is dropped.
    """

    min_rooms: int = 3
    max_rooms: int = 12
    min_side_m: float = 6.0
    max_side_m: float = 20.0
    room_area_m2: tuple[float, float] = (10.0, 18.0)
    min_room_m: float = 2.0
    min_shared_m: float = 1.2
    door_width_m: tuple[float, float] = (0.85, 1.0)
    extra_door_prob: float = 0.25
    wall_thickness_m: float = 0.12
    wall_height_m: float = 2.5
    ceiling_material: str = "white paint"
    atypical_share: float = 0.15
    goal_room_share: float = 1.0
    max_per_class: int = 6
    place_tries: int = 12

    def __post_init__(self):
        bad = []
        if not 1 <= self.min_rooms <= self.max_rooms:
            bad.append(f"rooms {self.min_rooms}..{self.max_rooms} (need 1 <= min_rooms <= max_rooms)")
        if not 0 < self.min_side_m <= self.max_side_m:
            bad.append(f"sides {self.min_side_m}..{self.max_side_m} m")
        if not 0 < self.room_area_m2[0] <= self.room_area_m2[1]:
            bad.append(f"room_area_m2 {self.room_area_m2}")
        if not 0 < self.door_width_m[0] <= self.door_width_m[1]:
            bad.append(f"door_width_m {self.door_width_m}")
        positive = ("min_room_m", "min_shared_m", "wall_thickness_m", "wall_height_m", "max_per_class", "place_tries")
        bad += [f"{k} {getattr(self, k)} (must be > 0)" for k in positive if not getattr(self, k) > 0]
        bad += [
            f"{k} {getattr(self, k)} (must lie in [0, 1])"
            for k in ("extra_door_prob", "atypical_share")
            if not 0 <= getattr(self, k) <= 1
        ]
        if not 0 < self.goal_room_share <= 1:
            bad.append(f"goal_room_share {self.goal_room_share} (must lie in (0, 1])")
        if bad:
            raise ValueError(f"house settings out of range: {'; '.join(bad)}")


@dataclass
class Room:
    """One room: type, rectangle [x0, x1] x [y0, y1] in metres, materials."""

    room_type: str
    rect: tuple[float, float, float, float]
    floor_material: str
    wall_material: str

    @property
    def area_m2(self) -> float:
        x0, y0, x1, y1 = self.rect
        return (x1 - x0) * (y1 - y0)


@dataclass
class Door:
    """A door between rooms ``rooms[0]`` and ``rooms[1]``.

    Attributes:
      axis: 0 when the wall runs along x (the door spans x at y = ``at``),
        1 when it runs along y (the door spans y at x = ``at``).
      at: coordinate of the wall, metres; span: (lo, hi) of the opening.
    """

    rooms: tuple[int, int]
    axis: int
    at: float
    span: tuple[float, float]

    @property
    def centre(self) -> tuple[float, float]:
        mid = 0.5 * (self.span[0] + self.span[1])
        return (mid, self.at) if self.axis == 0 else (self.at, mid)


@dataclass
class Box:
    """One box of the scene.

    Attributes:
      centre: (x, y, z) metres; half: (hx, hy, hz) half-sizes in metres, hx
        along the box's own x axis; yaw: rotation about +z, radians.
      class_id, material_id: vocabulary ids; instance_id: unique per object
        (walls and floors get their own too); room: index of its room.
      atypical: the object sits in a room its class is not favoured in.
    """

    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    yaw: float
    class_id: int
    material_id: int
    instance_id: int
    room: int
    atypical: bool = False


@dataclass
class House:
    """A generated house: rooms, doors and boxes (walls, floors, objects)."""

    seed: int
    size_m: tuple[float, float]
    rooms: list[Room]
    doors: list[Door]
    boxes: list[Box] = field(default_factory=list)

    def objects(self) -> list[Box]:
        """The object boxes (no walls, floors or ceilings)."""
        v = vocab()
        structural = (v.wall_id, v.floor_id, v.ceiling_id)
        return [b for b in self.boxes if b.class_id not in structural]


def blocks_agent(bottom_m: float, top_m: float) -> bool:
    """Whether a box spanning heights [bottom_m, top_m] is an obstacle to the base.

    The agent is a cylinder from the floor to ``AGENT.height_m``; boxes lying
    flush on the floor (top below 2 cm, e.g. floors) do not block it.
    """
    return bottom_m < AGENT.height_m and top_m > 0.02


def _priors() -> dict:
    return load_table("house_priors.json")


def _split_plan(
    rng: np.random.Generator, width: float, depth: float, n_rooms: int, min_room: float
) -> list[tuple[float, float, float, float]]:
    leaves = [(0.0, 0.0, width, depth)]
    while len(leaves) < n_rooms:
        order = sorted(
            range(len(leaves)), key=lambda i: -((leaves[i][2] - leaves[i][0]) * (leaves[i][3] - leaves[i][1]))
        )
        for i in order:
            x0, y0, x1, y1 = leaves[i]
            along_x = (x1 - x0) >= (y1 - y0)
            lo, hi = (x0, x1) if along_x else (y0, y1)
            if hi - lo < 2 * min_room:
                continue
            cut = rng.uniform(max(lo + min_room, lo + 0.35 * (hi - lo)), min(hi - min_room, lo + 0.65 * (hi - lo)))
            cut = round(cut, 2)
            leaves.pop(i)
            if along_x:
                leaves += [(x0, y0, cut, y1), (cut, y0, x1, y1)]
            else:
                leaves += [(x0, y0, x1, cut), (x0, cut, x1, y1)]
            break
        else:
            break  # nothing can be split further
    return leaves


def _shared_walls(rects, min_shared: float) -> list[tuple[int, int, int, float, float, float]]:
    """(a, b, axis, at, lo, hi) for each pair of rooms sharing a wall."""
    out = []
    for a in range(len(rects)):
        for b in range(a + 1, len(rects)):
            ax0, ay0, ax1, ay1 = rects[a]
            bx0, by0, bx1, by1 = rects[b]
            for at_a, at_b, axis, lo, hi in (
                (ay1, by0, 0, max(ax0, bx0), min(ax1, bx1)),
                (ay0, by1, 0, max(ax0, bx0), min(ax1, bx1)),
                (ax1, bx0, 1, max(ay0, by0), min(ay1, by1)),
                (ax0, bx1, 1, max(ay0, by0), min(ay1, by1)),
            ):
                if abs(at_a - at_b) < 1e-6 and hi - lo >= min_shared:
                    out.append((a, b, axis, at_a, lo, hi))
    return out


def _assign_types(rng, rects, priors) -> list[str]:
    rooms = priors["rooms"]
    order = sorted(range(len(rects)), key=lambda i: -((rects[i][2] - rects[i][0]) * (rects[i][3] - rects[i][1])))
    types: list[str | None] = [None] * len(rects)
    # Largest -> living room, next -> kitchen, smallest -> bathroom, next -> bedroom.
    slots = [order[0], order[1] if len(order) > 1 else None, order[-1], order[2] if len(order) > 3 else None]
    for t, i in zip(priors["required_rooms"], slots):
        if i is not None and types[i] is None:
            types[i] = t
    names = list(ROOM_TYPES)
    weights = np.array([rooms[t]["extra_room_weight"] for t in names], float)
    for i, t in enumerate(types):
        if t is None:
            x0, y0, x1, y1 = rects[i]
            w = weights.copy()
            if min(x1 - x0, y1 - y0) < 2.3:  # narrow rooms are halls and utility rooms
                w *= np.array([0.3, 1.5, 0.3, 0.2, 0.2, 0.6, 4.0, 2.0, 0.2, 0.2])
            types[i] = names[rng.choice(len(names), p=w / w.sum())]
    return types  # type: ignore[return-value]


def _plan(rng: np.random.Generator, cfg: HouseConfig, priors: dict):
    for _ in range(64):
        n_rooms = int(rng.integers(cfg.min_rooms, cfg.max_rooms + 1))
        area = n_rooms * rng.uniform(*cfg.room_area_m2)
        aspect = rng.uniform(0.7, 1.4)
        width = float(np.clip(round(math.sqrt(area * aspect), 1), cfg.min_side_m, cfg.max_side_m))
        depth = float(np.clip(round(area / width, 1), cfg.min_side_m, cfg.max_side_m))
        rects = _split_plan(rng, width, depth, n_rooms, cfg.min_room_m)
        if len(rects) < cfg.min_rooms:
            continue
        walls = _shared_walls(rects, cfg.min_shared_m)
        # Random spanning tree (Kruskal over shuffled shared walls).
        parent = list(range(len(rects)))

        def find(i):
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        chosen = []
        for k in rng.permutation(len(walls)):
            a, b = walls[k][0], walls[k][1]
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[ra] = rb
                chosen.append(walls[k])
            elif rng.random() < cfg.extra_door_prob:
                chosen.append(walls[k])
        if len({find(i) for i in range(len(rects))}) != 1:
            continue  # some room shares no usable wall: draw another plan
        doors = []
        for a, b, axis, at, lo, hi in chosen:
            w = rng.uniform(*cfg.door_width_m)
            margin = 0.5 * cfg.wall_thickness_m + 0.1
            start = rng.uniform(lo + margin, max(lo + margin, hi - margin - w))
            doors.append(Door((a, b), axis, at, (round(start, 3), round(start + w, 3))))
        return (width, depth), rects, doors
    raise RuntimeError("could not draw a connected floor plan in 64 tries")


class _Placer:
    """Grid bookkeeping for object placement (floor layer and wall layer)."""

    def __init__(self, house: House, cfg: HouseConfig):
        self.cell = GRID.cell_size_m
        w, d = house.size_m
        self.t = raster.GridTransform(
            (0.0, 0.0), self.cell, (int(math.ceil(d / self.cell)), int(math.ceil(w / self.cell)))
        )
        self.inside = np.zeros(self.t.shape, np.uint8)
        for room in house.rooms:
            x0, y0, x1, y1 = room.rect
            raster.fill_box(self.inside, self.t, ((x0 + x1) / 2, (y0 + y1) / 2), ((x1 - x0) / 2, (y1 - y0) / 2), 0.0)
        self.blocked = np.zeros(self.t.shape, np.uint8)  # walls and floor objects
        self.objects = np.zeros(self.t.shape, np.uint8)  # floor objects only
        self.keep_out = np.zeros(self.t.shape, np.uint8)  # door fronts
        self.wall_layer = np.zeros(self.t.shape, np.uint8)  # wall-mounted objects
        self.cfg = cfg

    def footprint(self, centre, half, yaw) -> np.ndarray:
        mask = np.zeros(self.t.shape, np.uint8)
        raster.fill_box(mask, self.t, centre, half, yaw)
        return mask.astype(bool)

    def navigable(self, blocked: np.ndarray) -> np.ndarray:
        free = self.inside.astype(bool) & ~blocked.astype(bool)
        return raster.inflate_free(free, AGENT.radius_m, self.cell)


def _wall_boxes(house: House, cfg: HouseConfig, next_id, v) -> list[Box]:
    boxes = []
    half_t = 0.5 * cfg.wall_thickness_m
    hz = 0.5 * cfg.wall_height_m
    for r, room in enumerate(house.rooms):
        x0, y0, x1, y1 = room.rect
        mat = v.material_id(room.wall_material)
        boxes.append(
            Box(
                ((x0 + x1) / 2, (y0 + y1) / 2, -0.025),
                ((x1 - x0) / 2, (y1 - y0) / 2, 0.025),
                0.0,
                v.floor_id,
                v.material_id(room.floor_material),
                next_id(),
                r,
            )
        )
        boxes.append(
            Box(
                ((x0 + x1) / 2, (y0 + y1) / 2, cfg.wall_height_m + 0.025),
                ((x1 - x0) / 2, (y1 - y0) / 2, 0.025),
                0.0,
                v.ceiling_id,
                v.material_id(cfg.ceiling_material),
                next_id(),
                r,
            )
        )
        sides = [  # (axis, at, lo, hi, inward sign)
            (0, y0, x0, x1, +1),
            (0, y1, x0, x1, -1),
            (1, x0, y0, y1, +1),
            (1, x1, y0, y1, -1),
        ]
        for axis, at, lo, hi, inward in sides:
            gaps = sorted(d.span for d in house.doors if r in d.rooms and d.axis == axis and abs(d.at - at) < 1e-6)
            cuts, start = [], lo
            for g0, g1 in gaps:
                cuts.append((start, g0))
                start = g1
            cuts.append((start, hi))
            for a, b in cuts:
                if b - a < 1e-3:
                    continue
                mid, off = 0.5 * (a + b), at + inward * half_t / 2
                if axis == 0:
                    c, h = (mid, off, hz), (0.5 * (b - a), half_t / 2, hz)
                else:
                    c, h = (off, mid, hz), (half_t / 2, 0.5 * (b - a), hz)
                boxes.append(Box(c, h, 0.0, v.wall_id, mat, next_id(), r))
    return boxes


def _draw_count(rng: np.random.Generator, mean: float) -> int:
    """Instances of one class in one room with expectation ``mean``.

    Bernoulli(mean) up to 1 (a bedroom with mean 1.0 always has its bed),
    else 1 + Poisson(mean - 1): fewer empty rooms than a plain Poisson.
    """
    if mean <= 1.0:
        return int(rng.random() < mean)
    return 1 + int(rng.poisson(mean - 1.0))


def _sample_counts(rng, house: House, cfg: HouseConfig, priors: dict) -> list[tuple[str, int, bool]]:
    """(class name, room index, atypical) for every object instance to place."""
    rooms = priors["rooms"]
    favoured = priors["favoured_min_count"]
    out = []
    for r, room in enumerate(house.rooms):
        for name, mean in rooms[room.room_type]["mean_count"].items():
            n = min(_draw_count(rng, mean), cfg.max_per_class)
            for _ in range(n):
                target, atypical = r, False
                if rng.random() < cfg.atypical_share:
                    others = [
                        k
                        for k, q in enumerate(house.rooms)
                        if rooms[q.room_type]["mean_count"].get(name, 0.0) < favoured
                    ]
                    if others:
                        target, atypical = int(rng.choice(others)), True
                out.append((name, target, atypical))
    return _cap_goal_rooms(rng, out, len(house.rooms), cfg.goal_room_share)


def _cap_goal_rooms(rng, todo: list[tuple[str, int, bool]], n_rooms: int, share: float) -> list[tuple[str, int, bool]]:
    """``todo`` with each goal category kept in at most ``max(1, round(share *
    n_rooms))`` of its rooms, drawn uniformly (no draw where none is over)."""
    cap = max(1, int(round(share * n_rooms)))
    keep: dict[str, set[int]] = {}
    for name in GOAL_CATEGORIES:
        rooms = sorted({r for n, r, _ in todo if n == name})
        if len(rooms) > cap:
            keep[name] = {int(r) for r in rng.choice(rooms, cap, replace=False)}
    return [t for t in todo if t[0] not in keep or t[1] in keep[t[0]]]


_ORDER = {"wall": 0, "free": 1, "on_top": 2, "wall_mounted": 3}


def _prepared_placer(house: House, cfg: HouseConfig, v, walls: list[Box]) -> _Placer:
    """Stage 1: the placement grids with the walls blocked and every door's
    front kept clear, so that doors remain passable."""
    placer = _Placer(house, cfg)
    for b in walls:
        if b.class_id == v.wall_id:
            placer.blocked |= placer.footprint(b.centre[:2], b.half[:2], b.yaw)
    for d in house.doors:
        (cx, cy), w = d.centre, d.span[1] - d.span[0]
        half = (0.5 * w + 0.2, 0.9) if d.axis == 0 else (0.9, 0.5 * w + 0.2)
        raster.fill_box(placer.keep_out, placer.t, (cx, cy), half, 0.0)
    return placer


_LEAVE_OUT = "leave out"  # _propose: a distractor with nothing to stand on


def _propose(rng, spec, room_rect, cfg: HouseConfig, supports: list[Box]):
    """Stage 2: one random pose for an object, by its placement mode:
    ((cx, cy, z0, w, dpt, hgt, yaw), mode), None where the room is too small
    for this try, or _LEAVE_OUT. On top of a support (one of ``supports``, the
    room's placed boxes of the classes it stands on), along a wall, mounted on
    one, or free on the floor (also where a goal category finds no support)."""
    wall_t = 0.5 * cfg.wall_thickness_m
    x0, y0, x1, y1 = room_rect
    ix0, iy0, ix1, iy1 = x0 + wall_t, y0 + wall_t, x1 - wall_t, y1 - wall_t
    scale = rng.uniform(0.85, 1.15)
    w, dpt, hgt = (s * scale for s in spec.size_m)
    mode = spec.placement
    z0 = 0.0
    if mode == "on_top":
        if supports:
            s = supports[int(rng.integers(len(supports)))]
            w, dpt = min(w, 1.6 * s.half[0]), min(dpt, 1.6 * s.half[1])
            u = rng.uniform(-1, 1, 2) * (np.array(s.half[:2]) - [w / 2, dpt / 2]).clip(0)
            cx, cy = np.asarray(s.centre[:2]) + rotate(u, s.yaw, np)
            return (cx, cy, s.centre[2] + s.half[2], w, dpt, hgt, s.yaw), mode
        if spec.name not in GOAL_CATEGORIES:
            return _LEAVE_OUT
        mode = "free"  # cushions and clothes with no support lie on the floor
    if mode in ("wall", "wall_mounted"):
        side = int(rng.integers(4))
        along_x = side < 2
        lo, hi = (ix0, ix1) if along_x else (iy0, iy1)
        if hi - lo < w + 0.1:
            return None
        pos = rng.uniform(lo + w / 2 + 0.05, hi - w / 2 - 0.05)
        inward = [+1, -1, +1, -1][side]
        wall_at = [iy0, iy1, ix0, ix1][side]
        off = wall_at + inward * dpt / 2
        cx, cy = (pos, off) if along_x else (off, pos)
        # The box's own x axis runs along the wall; its +y faces the room.
        yaw = (0.0, math.pi, -math.pi / 2, math.pi / 2)[side]
        if mode == "wall_mounted":
            z0 = spec.mount_height_m - hgt / 2
        return (cx, cy, z0, w, dpt, hgt, yaw), mode
    margin = 0.3
    if ix1 - ix0 < w + 2 * margin or iy1 - iy0 < w + 2 * margin:
        return None
    cx, cy = (
        rng.uniform(ix0 + margin + w / 2, ix1 - margin - w / 2),
        rng.uniform(iy0 + margin + w / 2, iy1 - margin - w / 2),
    )
    yaw = float(rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2]))
    return (cx, cy, z0, w, dpt, hgt, yaw), mode


def _claim(placer: _Placer, pose, mode: str, door_cells) -> bool:
    """Stage 3: whether the proposed pose is free, and if so mark it taken.
    Objects may touch walls, not each other or a door's front; every door
    cell stays navigable, all doors stay connected, and the object stays
    within success distance of the navigable area."""
    cx, cy, z0, w, dpt, hgt, yaw = pose
    fp = placer.footprint((cx, cy), (w / 2, dpt / 2), yaw)
    if not fp.any():
        return False
    if mode == "wall_mounted" and (placer.wall_layer.astype(bool) & fp).any():
        return False
    if mode != "wall_mounted" or blocks_agent(z0, z0 + hgt):
        if ((placer.objects.astype(bool) | placer.keep_out.astype(bool)) & fp).any():
            return False
        trial = placer.blocked | fp
        nav = placer.navigable(trial)
        labels = raster.components(nav)
        door_labels = {int(labels[c[0], c[1]]) for c in door_cells if placer.t.contains(c) and nav[c[0], c[1]]}
        if (
            len(door_labels) != 1
            or 0 in door_labels
            or any(not nav[c[0], c[1]] for c in door_cells if placer.t.contains(c))
        ):
            return False
        main = labels == next(iter(door_labels))
        if raster.distance_to_mask_m(main, placer.cell)[fp].min() > EPISODE.success_distance_m:
            return False
        placer.blocked = trial.astype(np.uint8)
        placer.objects |= fp
    if mode == "wall_mounted":
        placer.wall_layer |= fp
    return True


def _place_objects(rng, house: House, cfg: HouseConfig, next_id, v, walls: list[Box]) -> list[Box]:
    """Every sampled instance (walls first, then free, on-top and wall-mounted
    objects, larger first) in up to ``cfg.place_tries`` proposals each."""
    placer = _prepared_placer(house, cfg, v, walls)
    door_cells = [placer.t.world_to_cell(np.array(d.centre)) for d in house.doors]
    todo = _sample_counts(rng, house, cfg, _priors())
    todo.sort(key=lambda t: (_ORDER[v.objects[t[0]].placement], -v.objects[t[0]].size_m[0] * v.objects[t[0]].size_m[1]))
    placed: list[Box] = []
    for name, r, atypical in todo:
        spec = v.objects[name]
        # Nothing is placed during one object's tries, so its supports are found once.
        supports = [b for b in placed if b.room == r and v.classes[b.class_id] in spec.supports]
        for _ in range(cfg.place_tries):
            proposal = _propose(rng, spec, house.rooms[r].rect, cfg, supports)
            if proposal is _LEAVE_OUT:
                break
            if proposal is None:
                continue
            pose, mode = proposal
            if mode != "on_top" and not _claim(placer, pose, mode, door_cells):
                continue
            cx, cy, z0, w, dpt, hgt, yaw = pose
            box = Box(
                (cx, cy, z0 + hgt / 2),
                (w / 2, dpt / 2, hgt / 2),
                yaw,
                spec.class_id,
                v.material_id(spec.material),
                0,
                r,
                atypical,
            )
            placed.append(_with_id(box, next_id()))
            break
    return placed


def _with_id(box: Box, instance_id: int) -> Box:
    box.instance_id = instance_id
    return box


def generate_house(seed: int, config: HouseConfig | None = None) -> House:
    """Draw the house of ``seed`` (same seed and config, same house).

    Args:
      seed: non-negative integer.
      config: generator settings (default ``HouseConfig()``).

    Returns:
      House with rooms, doors and boxes (floors, walls, objects).
    """
    if seed < 0:
        raise ValueError(f"house seed must be non-negative, got {seed}")
    cfg = config or HouseConfig()
    if not 1 <= cfg.min_rooms <= cfg.max_rooms:
        raise ValueError(f"need 1 <= min_rooms <= max_rooms, got {cfg.min_rooms}, {cfg.max_rooms}")
    priors = _priors()
    v = vocab()
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x0F6]))
    size, rects, doors = _plan(rng, cfg, priors)
    types = _assign_types(rng, rects, priors)
    rooms = []
    for rect, t in zip(rects, types):
        pal = priors["rooms"][t]
        rooms.append(
            Room(
                t,
                rect,
                pal["floor_materials"][int(rng.integers(len(pal["floor_materials"])))],
                pal["wall_materials"][int(rng.integers(len(pal["wall_materials"])))],
            )
        )
    house = House(seed=seed, size_m=size, rooms=rooms, doors=doors)
    counter = iter(range(1, 1 << 30))

    def next_id() -> int:
        return next(counter)

    walls = _wall_boxes(house, cfg, next_id, v)
    house.boxes = walls + _place_objects(rng, house, cfg, next_id, v, walls)
    return house


def room_shares(houses: list[House]) -> np.ndarray:
    """float64[G, T]: the share of each goal category's instances in
    ``houses`` that stand in a room of each type (``ROOM_TYPES``); a row of
    zeros for a category without an instance."""
    counts = np.zeros((len(GOAL_CATEGORIES), len(ROOM_TYPES)))
    for house in houses:
        for b in house.objects():
            if b.class_id < len(GOAL_CATEGORIES):
                counts[b.class_id, ROOM_TYPES.index(house.rooms[b.room].room_type)] += 1
    return counts / np.maximum(counts.sum(1, keepdims=True), 1)
