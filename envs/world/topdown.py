"""A top-down picture of a house: rooms, walls, doors, furniture, robots and paths.

The static part (rooms, walls, doors, furniture, labels) is drawn once per (house, scale, labels)
with matplotlib's Agg canvas and cached; robots, paths and highlighted nodes are drawn on a copy
with numpy, so a frame for ``render_mode="rgb_array"`` costs little more than a copy.

``python -m envs.world.topdown HOUSE -o out.png`` writes the picture of a shipped house (``paper-house1``), a
generated house of the splits by the name they give it (``gen-train-house0``, see
:func:`envs.tasks.splits.generated_houses`) or a house file.
"""

from __future__ import annotations

import argparse
import weakref
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from envs.world.catalog import CLASS_COLORS, CLASS_ID, ROOM_COLORS
from envs.world.house import DELTAS, OUTSIDE, House

OUTSIDE_COLOR = (255, 255, 255)
WALL_COLOR = (40, 40, 50)
FRAME_COLOR = CLASS_COLORS[CLASS_ID["door_frame"]]
ROBOT_COLOR = CLASS_COLORS[CLASS_ID["robot"]]
# Distinguishable colours for paths / highlighted regions, cycled.
PATH_COLORS: tuple[tuple[int, int, int], ...] = (
    (30, 90, 220), (230, 120, 0), (150, 40, 170), (0, 150, 140), (200, 30, 90),
)
HIGHLIGHT_COLOR = (255, 200, 0)
SHORT_NAMES = {
    "dining_table": "table", "kitchen_counter": "counter", "coffee_table": "c.table", "washing_machine": "washer",
    "exercise_bike": "bike", "toy_box": "toys", "nightstand": "nstand", "bookshelf": "books", "wardrobe": "wardrobe",
}

_BACKGROUNDS: weakref.WeakKeyDictionary[House, dict[tuple[int, bool], np.ndarray]] = weakref.WeakKeyDictionary()


def topdown(
    house: House,
    robots: Iterable[Sequence[int]] | None = None,
    paths: Iterable[Sequence[Sequence[int]]] | None = None,
    scale: int = 24,
    labels: bool = True,
    highlight: Iterable[Iterable[Sequence[int]]] | None = None,
) -> np.ndarray:
    """RGB picture ``uint8 [rows * scale, cols * scale, 3]`` of ``house`` seen from above.

    ``robots``: poses ``(row, col, heading)`` drawn as triangles pointing along the heading.
    ``paths``: node sequences ``[(row, col), ...]`` (poses are accepted; the heading is ignored) drawn as
    polylines through node centres. ``highlight``: node sets (e.g. waypoint regions) tinted in place.
    Node ``(r, c)`` covers pixels ``[r * scale, (r + 1) * scale) x [c * scale, (c + 1) * scale)``.
    """
    if not (isinstance(scale, (int, np.integer)) and scale >= 4):
        raise ValueError(f"scale must be an integer of at least 4 pixels per metre, got {scale!r}")
    scale = int(scale)
    image = background(house, scale, labels).copy()
    for k, region in enumerate(highlight or ()):
        _tint_nodes(image, region, scale, PATH_COLORS[k % len(PATH_COLORS)] if k else HIGHLIGHT_COLOR)
    for k, path in enumerate(paths or ()):
        _draw_path(image, path, scale, PATH_COLORS[k % len(PATH_COLORS)])
    for pose in robots or ():
        _draw_robot(image, pose, scale)
    return image


def background(house: House, scale: int = 24, labels: bool = True) -> np.ndarray:
    """The cached static picture (read-only); :func:`topdown` draws on a copy of it."""
    per_house = _BACKGROUNDS.setdefault(house, {})
    key = (int(scale), bool(labels))
    if key not in per_house:
        image = _draw_background(house, int(scale), bool(labels))
        image.setflags(write=False)
        per_house[key] = image
    return per_house[key]


def _draw_background(house: House, scale: int, labels: bool) -> np.ndarray:
    rows, cols = house.grid_shape
    palette = np.array([ROOM_COLORS[room.type] for room in house.rooms] + [OUTSIDE_COLOR], dtype=np.uint8)
    room_index = np.where(house.room_map == OUTSIDE, len(house.rooms), house.room_map)
    image = palette[room_index].repeat(scale, axis=0).repeat(scale, axis=1)
    # Faint grid lines at the node boundaries help read positions.
    grid = image.copy()
    grid[::scale, :] = (grid[::scale, :] * 0.92).astype(np.uint8)
    grid[:, ::scale] = (grid[:, ::scale] * 0.92).astype(np.uint8)
    image = np.where((house.room_map != OUTSIDE).repeat(scale, 0).repeat(scale, 1)[:, :, None], grid, image)

    for index, item in enumerate(house.furniture):
        x0, y0, x1, y1 = (int(round(v * scale)) for v in item.footprint)
        color = np.array(CLASS_COLORS[CLASS_ID[item.kind]], dtype=np.int32)
        image[y0:y1, x0:x1] = color
        edge = (color * 0.55).astype(np.uint8)
        image[y0:y1, [x0, max(x0, x1 - 1)]] = edge
        image[[y0, max(y0, y1 - 1)], x0:x1] = edge

    thick = max(2, scale // 8)
    for x0, y0, x1, y1 in house.wall_segments:
        half = thick / 2
        _fill_rect(image, x0 * scale - half, y0 * scale - half, x1 * scale + half, y1 * scale + half, WALL_COLOR)
    # Doors are gaps in the walls; a "door" (with a frame) gets a frame mark at both jambs.
    for door in house.doors:
        if door.kind != "door":
            continue
        (r0, c0), (r1, c1) = door.edge
        mark = max(2, scale // 5)
        if r0 == r1:  # vertical opening at x = c0 + 1 from y = r0 to r0 + 1
            x = (c0 + 1) * scale
            for y in (r0 * scale, (r0 + 1) * scale):
                _fill_rect(image, x - thick, y - mark / 2, x + thick, y + mark / 2, FRAME_COLOR)
        else:  # horizontal opening at y = r0 + 1 from x = c0 to c0 + 1
            y = (r0 + 1) * scale
            for x in (c0 * scale, (c0 + 1) * scale):
                _fill_rect(image, x - mark / 2, y - thick, x + mark / 2, y + thick, FRAME_COLOR)
    if labels:
        image = _draw_labels(house, image, scale)
    return image


def _draw_labels(house: House, image: np.ndarray, scale: int) -> np.ndarray:
    """Room names and short furniture labels, drawn with matplotlib onto an Agg canvas of the same size."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    height, width = image.shape[:2]
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(image, interpolation="nearest", extent=(0, width, height, 0))
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.axis("off")
    points_per_pixel = 72.0 / dpi
    for index, room in enumerate(house.rooms):
        cells = np.argwhere(house.room_map == index)
        # Label at the room cell nearest the mean, so L-shaped rooms get the label inside them.
        mean = cells.mean(axis=0)
        r, c = cells[np.argmin(((cells - mean) ** 2).sum(axis=1))]
        ax.text((c + 0.5) * scale, (r + 0.5) * scale, room.name.replace("_", " "), ha="center", va="center",
                fontsize=max(5.0, 0.42 * scale * points_per_pixel), color=(0.1, 0.1, 0.15), fontweight="bold",
                clip_on=True)
    for item in house.furniture:
        cx, cy = item.center
        ax.text(cx * scale, cy * scale, SHORT_NAMES.get(item.kind, item.kind), ha="center", va="center",
                fontsize=max(4.0, 0.3 * scale * points_per_pixel), color="white",
                bbox={"boxstyle": "round,pad=0.1", "fc": (0, 0, 0, 0.45), "ec": "none"}, clip_on=True)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    out = np.array(image)  # keep the exact size even if the canvas rounds its size
    h, w = min(height, rgba.shape[0]), min(width, rgba.shape[1])
    out[:h, :w] = rgba[:h, :w, :3]
    return out


def _fill_rect(image: np.ndarray, x0: float, y0: float, x1: float, y1: float, color) -> None:
    h, w = image.shape[:2]
    xa, xb = max(0, int(round(x0))), min(w, int(round(x1)))
    ya, yb = max(0, int(round(y0))), min(h, int(round(y1)))
    if xa < xb and ya < yb:
        image[ya:yb, xa:xb] = color


def _tint_nodes(image: np.ndarray, nodes: Iterable[Sequence[int]], scale: int, color) -> None:
    tint = np.array(color, dtype=np.float32)
    for node in nodes:
        r, c = int(node[0]), int(node[1])
        block = image[r * scale:(r + 1) * scale, c * scale:(c + 1) * scale]
        block[:] = (0.55 * block + 0.45 * tint).astype(np.uint8)


def _draw_path(image: np.ndarray, path: Sequence[Sequence[int]], scale: int, color) -> None:
    points = np.array([((p[1] + 0.5) * scale, (p[0] + 0.5) * scale) for p in path], dtype=np.float64).reshape(-1, 2)
    if len(points) == 0:
        return
    half = max(1, scale // 12)
    h, w = image.shape[:2]
    samples = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(2, int(np.ceil(np.abs(b - a).max())) + 1)
        samples.append(a + (b - a) * np.linspace(0.0, 1.0, n)[:, None])
    xy = np.rint(np.concatenate(samples)).astype(np.int64)
    # Stamp a (2 half + 1)-pixel square at every sample: a thick line.
    ox, oy = np.meshgrid(np.arange(-half, half + 1), np.arange(-half, half + 1))
    xs = (xy[:, 0:1] + ox.ravel()[None, :]).ravel()
    ys = (xy[:, 1:2] + oy.ravel()[None, :]).ravel()
    ok = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
    image[ys[ok], xs[ok]] = color
    # Mark the start with a dot.
    sx, sy = xy[0]
    _fill_rect(image, sx - 2 * half, sy - 2 * half, sx + 2 * half + 1, sy + 2 * half + 1, color)


def _draw_robot(image: np.ndarray, pose: Sequence[int], scale: int) -> None:
    r, c, heading = (int(v) for v in pose)
    dr, dc = DELTAS[heading % 4]
    rr, rc = DELTAS[(heading + 1) % 4]
    centre = np.array([(c + 0.5) * scale, (r + 0.5) * scale])
    fwd, right = np.array([dc, dr], dtype=np.float64), np.array([rc, rr], dtype=np.float64)
    tip = centre + 0.42 * scale * fwd
    left_base = centre - 0.32 * scale * fwd - 0.3 * scale * right
    right_base = centre - 0.32 * scale * fwd + 0.3 * scale * right
    tri = np.stack([tip, right_base, left_base])
    x0, y0 = np.floor(tri.min(axis=0)).astype(int)
    x1, y1 = np.ceil(tri.max(axis=0)).astype(int) + 1
    h, w = image.shape[:2]
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
    if x0 >= x1 or y0 >= y1:
        return
    ys, xs = np.mgrid[y0:y1, x0:x1]
    px, py = xs + 0.5, ys + 0.5

    def side(a, b):
        return (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0])

    s0, s1, s2 = side(tri[0], tri[1]), side(tri[1], tri[2]), side(tri[2], tri[0])
    inside = ((s0 >= 0) & (s1 >= 0) & (s2 >= 0)) | ((s0 <= 0) & (s1 <= 0) & (s2 <= 0))
    block = image[y0:y1, x0:x1]
    block[inside] = ROBOT_COLOR


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: write the top-down picture of a house to a PNG file."""
    from envs.world.house import load_house

    parser = argparse.ArgumentParser(prog="python -m envs.world.topdown", description=__doc__.splitlines()[0])
    parser.add_argument("house", help="a shipped house name (e.g. paper-house1), a generated house as the splits "
                                      "name it (e.g. gen-train-house0) or a house JSON file")
    parser.add_argument("-o", "--output", help="PNG file to write (default: HOUSE.png in the current folder)")
    parser.add_argument("--scale", type=int, default=24, help="pixels per metre (default 24)")
    parser.add_argument("--no-labels", action="store_true", help="leave out room and furniture labels")
    args = parser.parse_args(argv)
    try:
        house = load_house(args.house)
    except (KeyError, FileNotFoundError, ValueError) as error:
        parser.error(str(error.args[0] if isinstance(error, KeyError) else error))
    image = topdown(house, scale=args.scale, labels=not args.no_labels)
    output = Path(args.output or f"{house.name}.png")
    output.parent.mkdir(parents=True, exist_ok=True)  # as benchmark replay does
    import matplotlib.image

    matplotlib.image.imsave(output, image)
    print(f"wrote {output} ({image.shape[1]} x {image.shape[0]} pixels) for {house!r}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
