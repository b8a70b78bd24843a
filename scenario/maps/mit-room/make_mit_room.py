#!/usr/bin/env python3
"""Generate the `mit-room` floor plan and patrol graph (authored for patrolbench).

The SAUDE paper's real-robot experiments (sections 5.6-5.7, Fig. 12) ran in an MIT conference
room with ten patrol targets, folded tables used as portable walls and one person walking
around. That map is not published. This script authors a plausible stand-in after the paper's
description; it is NOT the MIT map.

Layout (map frame, metres, origin at the lower-left corner, 15 x 12 m at 0.05 m/px):

    +---------------------------------+----------------+
    | 2                               |            8   |
    |        +--------------+         |                |
    |        | conf. table  |       0 = 1  (door V1-N) |   east-north office
    |        +--------------+         |      9         |
    |             3                   +-----==---------+   (door H2)
    +--==----------------------==-----+                |
    |  (door H1-W)         (door H1-E)| 6              |   east-south office
    | 4        [table]            5   =    [desk]      |
    |                                 |            7   |
    +---------------------------------+----------------+
              lobby                  (door V1-S)

The paper notes that blocking "the road between target zero and one" made target eight slow to
reach (Fig. 12); here targets 0 and 1 face each other through the north door of the east wall
and 8 is the far corner of the east-north office, so the portable wall `north-door` plays that
part. Doors are 1.4 m wide (the brief asks for at least 1.0 m).

Edge costs are path lengths in pixels (rounded) of the shortest 8-connected path between the two
vertices over cells that keep the robot's radius (0.178 m) clear of every wall: the same notion
as the ROS patrolling simulator's graphs (path length in pixels, not Euclidean distance).

Run from this folder: `python3 make_mit_room.py` (standard library only); it rewrites
mit-room.pgm, mit-room.yaml, mit-room.graph and mit-room-graph.png (a picture of the graph's
edge paths over the plan, the portable walls' doorways in orange) and checks every requirement
it can.
"""

import heapq
import math
import os
import struct
import zlib

RES = 0.05  # m / px
W_M, H_M = 15.0, 12.0
W, H = int(round(W_M / RES)), int(round(H_M / RES))  # 300 x 240 px
ROBOT_RADIUS = 0.178  # Kobuki base
VERTEX_CLEARANCE = 0.6  # m from any wall or table to a patrol vertex
DOOR = 1.4  # m, every doorway

T = 0.2  # wall thickness (m)

# Static obstacles as axis-aligned rectangles (x0, y0, x1, y1) in metres.
RECTS = []


def wall(x0, y0, x1, y1):
    RECTS.append((x0, y0, x1, y1))


def wall_with_doors_h(y0, y1, x0, x1, doors):
    """A horizontal wall from x0 to x1 with doorways [(a, b), ...] cut out of it."""
    x = x0
    for a, b in sorted(doors):
        assert b - a >= 1.0 - 1e-9, "doorway narrower than 1.0 m"
        wall(x, y0, a, y1)
        x = b
    wall(x, y0, x1, y1)


def wall_with_doors_v(x0, x1, y0, y1, doors):
    """A vertical wall from y0 to y1 with doorways [(a, b), ...] cut out of it."""
    y = y0
    for a, b in sorted(doors):
        assert b - a >= 1.0 - 1e-9, "doorway narrower than 1.0 m"
        wall(x0, y, x1, a)
        y = b
    wall(x0, y, x1, y1)


# Outer walls.
wall(0.0, 0.0, W_M, T)
wall(0.0, H_M - T, W_M, H_M)
wall(0.0, 0.0, T, H_M)
wall(W_M - T, 0.0, W_M, H_M)
# H1: conference room (north) / lobby (south), two doors.
H1_Y = (4.8, 5.0)
H1_WEST_DOOR = (1.6, 1.6 + DOOR)
H1_EAST_DOOR = (6.8, 6.8 + DOOR)
wall_with_doors_h(*H1_Y, T, 10.0, [H1_WEST_DOOR, H1_EAST_DOOR])
# V1: west half / east offices, a south door (lobby <-> east-south office) and a north door
# (conference room <-> east-north office).
V1_X = (10.0, 10.2)
V1_SOUTH_DOOR = (1.9, 1.9 + DOOR)
V1_NORTH_DOOR = (7.9, 7.9 + DOOR)
wall_with_doors_v(*V1_X, T, H_M - T, [V1_SOUTH_DOOR, V1_NORTH_DOOR])
# H2: east-south office / east-north office, one door.
H2_Y = (5.8, 6.0)
H2_DOOR = (11.9, 11.9 + DOOR)
wall_with_doors_h(*H2_Y, 10.2, W_M - T, [H2_DOOR])
# Tables and desks (fixed obstacles).
wall(3.2, 7.4, 6.8, 9.4)  # the conference table
wall(4.2, 1.9, 5.8, 3.1)  # a lobby table
wall(12.4, 2.4, 14.2, 3.4)  # a desk in the east-south office
wall(12.2, 9.6, 13.6, 10.4)  # a desk in the east-north office

# The ten patrol targets (metres), ids 0..9.
VERTICES = [
    (8.8, 8.6),  # 0 conference room, east end, facing the north door
    (11.4, 8.6),  # 1 east-north office, west side, behind the north door
    (1.4, 10.6),  # 2 conference room, north-west corner
    (5.0, 6.2),  # 3 conference room, south of the table
    (1.4, 2.2),  # 4 lobby, west
    (8.8, 2.6),  # 5 lobby, east, by the south door
    (11.4, 2.6),  # 6 east-south office, west side
    (13.8, 1.2),  # 7 east-south office, south-east corner
    (13.8, 11.0),  # 8 east-north office, north-east corner
    (12.6, 7.2),  # 9 east-north office, above the inner door
]
EDGES = [
    (0, 1), (0, 2), (0, 3), (2, 3), (2, 4), (3, 4), (3, 5), (4, 5),
    (5, 6), (6, 7), (6, 9), (7, 9), (9, 1), (9, 8), (1, 8),
]


def rasterise():
    """Occupancy per cell, row 0 = bottom row (map frame)."""
    occ = [[False] * W for _ in range(H)]
    for x0, y0, x1, y1 in RECTS:
        c0, c1 = int(math.floor(x0 / RES + 1e-9)), int(math.ceil(x1 / RES - 1e-9))
        r0, r1 = int(math.floor(y0 / RES + 1e-9)), int(math.ceil(y1 / RES - 1e-9))
        for r in range(max(r0, 0), min(r1, H)):
            row = occ[r]
            for c in range(max(c0, 0), min(c1, W)):
                row[c] = True
    return occ


def distance_to_walls(occ):
    """Euclidean distance (m) from each cell centre to the nearest occupied cell, capped at 2 m."""
    cap = int(2.0 / RES)
    walls = [(r, c) for r in range(H) for c in range(W) if occ[r][c]]
    dist = [[cap * RES] * W for _ in range(H)]
    # Brute force over a window: the image is small and this runs once.
    for r, c in walls:
        for dr in range(-cap, cap + 1):
            rr = r + dr
            if rr < 0 or rr >= H:
                continue
            for dc in range(-cap, cap + 1):
                cc = c + dc
                if 0 <= cc < W and not occ[rr][cc]:
                    d = math.hypot(dr, dc) * RES
                    if d < dist[rr][cc]:
                        dist[rr][cc] = d
    return dist


def cell_of(p):
    return int(round(p[1] / RES)), int(round(p[0] / RES))  # (row, col) of the vertex pixel


def shortest_px(passable, a, b):
    """Length (px) and cells of the shortest 8-connected path from cell a to b over passable cells."""
    inf = float("inf")
    best = {a: 0.0}
    parent = {}
    heap = [(0.0, a)]
    steps = [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == b:
            path = [b]
            while path[-1] != a:
                path.append(parent[path[-1]])
            return d, path
        if d > best.get((r, c), inf):
            continue
        for dr, dc, w in steps:
            rr, cc = r + dr, c + dc
            if 0 <= rr < H and 0 <= cc < W and passable[rr][cc]:
                # no corner cutting past a blocked cell
                if dr and dc and not (passable[r][cc] and passable[rr][c]):
                    continue
                nd = d + w
                if nd < best.get((rr, cc), inf):
                    best[(rr, cc)] = nd
                    parent[(rr, cc)] = (r, c)
                    heapq.heappush(heap, (nd, (rr, cc)))
    raise SystemExit(f"no path between cells {a} and {b}")


# 3 x 5 bitmap digits for the picture's vertex labels.
DIGITS = ["111101101101111", "010110010010111", "111001111100111", "111001111001111", "101101111001001",
          "111100111001111", "111100111101111", "111001001001001", "111101111101111", "111101111001111"]


def write_png(path, rgb_rows):
    """A minimal RGB PNG writer (standard library only); rows top first."""
    h, w = len(rgb_rows), len(rgb_rows[0])
    raw = b"".join(b"\x00" + bytes(v for px in row for v in px) for row in rgb_rows)

    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(raw, 9)))
        f.write(chunk(b"IEND", b""))


def picture(occ, paths, scale=2):
    """The plan (black walls), the edges' paths (blue), the portable walls' doorways (orange) and
    the vertices (red, with their ids), scaled up; returns rows top first."""
    img = [[(0, 0, 0) if occ[r][c] else (255, 255, 255) for c in range(W)] for r in range(H)]
    for path in paths:
        for r, c in path:
            img[r][c] = (60, 110, 230)
    for x0, x1, y0, y1 in [(V1_X[0], V1_X[1], *V1_NORTH_DOOR), (*H1_WEST_DOOR, *H1_Y)]:
        for r in range(int(y0 / RES), int(y1 / RES)):
            for c in range(int(x0 / RES), int(x1 / RES)):
                img[r][c] = (245, 150, 30)
    for i, v in enumerate(VERTICES):
        r0, c0 = cell_of(v)
        for dr in range(-4, 5):
            for dc in range(-4, 5):
                if dr * dr + dc * dc <= 16:
                    img[r0 + dr][c0 + dc] = (220, 30, 30)
        glyph = DIGITS[i]
        for gr in range(5):
            for gc in range(3):
                if glyph[gr * 3 + gc] == "1":
                    for k in range(2):
                        for m in range(2):
                            img[r0 + 14 - gr * 2 - k][c0 + 6 + gc * 2 + m] = (0, 0, 0)
    rows = []
    for r in reversed(range(H)):
        row = [px for px in img[r] for _ in range(scale)]
        rows += [row] * scale
    return rows


def compass(dx, dy):
    names = ["E", "NE", "N", "NW", "W", "SW", "S", "SE"]
    return names[int(round(math.atan2(dy, dx) / (math.pi / 4))) % 8]


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    occ = rasterise()
    dist = distance_to_walls(occ)
    for i, v in enumerate(VERTICES):
        r, c = cell_of(v)
        assert dist[r][c] >= VERTEX_CLEARANCE - 1e-9, f"vertex {i} is {dist[r][c]:.2f} m from a wall"
    passable = [[dist[r][c] > ROBOT_RADIUS for c in range(W)] for r in range(H)]

    # PGM (binary P5): 254 free, 0 occupied; the top image row is the top (max y) of the map.
    with open(os.path.join(here, "mit-room.pgm"), "wb") as f:
        f.write(f"P5\n# mit-room: authored for patrolbench (make_mit_room.py), not the MIT map\n{W} {H}\n255\n".encode())
        f.write(bytes(0 if occ[r][c] else 254 for r in reversed(range(H)) for c in range(W)))
    with open(os.path.join(here, "mit-room.yaml"), "w") as f:
        f.write(
            "image: mit-room.pgm\n"
            f"resolution: {RES}\n"
            "origin: [0.0, 0.0, 0.0]\n"
            "negate: 0\n"
            "occupied_thresh: 0.65\n"
            "free_thresh: 0.196\n"
        )

    costs = {}
    paths = []
    for a, b in EDGES:
        d, path = shortest_px(passable, cell_of(VERTICES[a]), cell_of(VERTICES[b]))
        costs[(a, b)] = costs[(b, a)] = int(round(d))
        paths.append(path)
    neighbours = {i: [] for i in range(len(VERTICES))}
    for a, b in EDGES:
        neighbours[a].append(b)
        neighbours[b].append(a)

    lines = [str(len(VERTICES)), str(W), str(H), str(RES), "0", "0", ""]
    for i, (x, y) in enumerate(VERTICES):
        ns = sorted(neighbours[i])
        lines += [str(i), str(int(round(x / RES))), str(int(round(y / RES))), str(len(ns))]
        for n in ns:
            nx, ny = VERTICES[n]
            lines += [str(n), compass(nx - x, ny - y), str(costs[(i, n)])]
        lines.append("")
    with open(os.path.join(here, "mit-room.graph"), "w") as f:
        f.write("\n".join(lines))
    write_png(os.path.join(here, "mit-room-graph.png"), picture(occ, paths))
    for (a, b), c in sorted(costs.items()):
        if a < b:
            print(f"edge {a}-{b}: {c} px = {c * RES:.2f} m")


if __name__ == "__main__":
    main()
