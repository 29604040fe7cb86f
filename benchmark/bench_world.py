"""Speed of the world: raycaster rays per second, per-house view-cache build time and memory, and
robot compositing pairs per second.

``python -m benchmark.bench_world [--repeats N] [--houses NAME ...]``. Timings are medians over
repeats; the view cache is built from scratch (memo bypassed) for each timed repeat.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np

from envs.world.render import Camera, render_views
from envs.world.views import build_view_table, all_poses, composite_robots, robot_sprites


def _median_seconds(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _houses(names: Sequence[str] | None) -> list:
    """The houses to measure: the given names or files, each of which must load (else ``ValueError``
    naming it and the shipped houses); without names every shipped house that loads (the others are
    skipped with a note), else a generated one."""
    from envs.world.house import load_house, shipped_houses

    if names:
        houses = []
        for name in names:
            try:
                houses.append(load_house(name))
            except KeyError as error:  # "unknown house 'x'; did you mean ...? (shipped: ...)"
                raise ValueError(f"--houses: {error.args[0]}") from None
            except (FileNotFoundError, ValueError) as error:
                raise ValueError(f"--houses: {name}: {error} (shipped houses: {', '.join(shipped_houses())})") from None
        return houses
    houses = []
    for name in shipped_houses():
        try:
            houses.append(load_house(name))
        except (KeyError, FileNotFoundError, ValueError) as error:
            print(f"  skipping {name}: {error}")
    if not houses:
        try:
            from envs.world.generate import generate_house
        except ImportError:
            generate_house = None
        if generate_house is not None:
            houses.append(generate_house(np.random.default_rng(0), rows=23, cols=18, name="generated-23x18"))
    return houses


def main(argv: Sequence[str] | None = None) -> int:
    """Print the world's speed figures.

    An unknown ``--houses`` name or file, or a bad camera size, prints one ``error: ...`` line and
    exits 2 before anything is measured.
    """
    parser = argparse.ArgumentParser(prog="python -m benchmark bench world",
                                     description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats per figure (median reported)")
    parser.add_argument("--houses", nargs="+", help="house names or files (default: every shipped house)")
    parser.add_argument("--width", type=int, default=32, help="camera image width in pixels (default 32)")
    parser.add_argument("--height", type=int, default=32, help="camera image height in pixels (default 32)")
    parser.add_argument("--hfov", type=float, default=90.0,
                        help="camera horizontal field of view in degrees (default 90)")
    args = parser.parse_args(argv)
    try:
        if args.width < 1 or args.height < 1:
            raise ValueError(f"--width and --height must be at least 1, got {args.width} x {args.height}")
        if not 0 < args.hfov < 180:
            raise ValueError(f"--hfov must be between 0 and 180 degrees, got {args.hfov:g}")
        houses = _houses(args.houses)
    except ValueError as error:
        print(f"error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    camera = Camera(width=args.width, height=args.height, hfov=args.hfov)
    repeats = max(1, args.repeats)
    print(f"camera {camera.width}x{camera.height}, hfov {camera.hfov:g} deg; median of {repeats} repeat(s)")
    if not houses:
        print("no houses to measure")
        return 1

    for house in houses:
        poses = all_poses(house)
        rays = len(poses) * camera.width * camera.height
        seconds = _median_seconds(lambda: build_view_table(house, camera), repeats)
        table = build_view_table(house, camera)
        rows, cols = house.grid_shape
        print(f"{house.name}: {rows}x{cols} nodes, {len(poses)} poses, {len(house.wall_segments)} wall segments, "
              f"{len(house.furniture)} furniture: all views rendered and cached in {seconds:.3f} s "
              f"({rays / seconds / 1e6:.2f} M rays/s), cache {table.nbytes / 2**20:.2f} MiB")

    # Raycaster throughput on the largest house: a fixed batch of poses, no caching.
    house = max(houses, key=lambda h: int(h.walkable.sum()))
    poses = all_poses(house)
    batch = poses[np.linspace(0, len(poses) - 1, min(len(poses), 512)).astype(int)]
    seconds = _median_seconds(lambda: render_views(house, batch, camera), repeats)
    rays = len(batch) * camera.width * camera.height
    print(f"raycaster: {rays / seconds / 1e6:.2f} M rays/s "
          f"({len(batch)} views of {house.name} in {seconds * 1e3:.1f} ms)")

    # Compositing: every viewer sees one other robot drawn from the sprites, gathered from the cache.
    start = time.perf_counter()
    sprites = robot_sprites(camera)
    print(f"robot sprites: built in {time.perf_counter() - start:.2f} s, reach {sprites.reach}, "
          f"{sprites.nbytes / 2**20:.1f} MiB")
    table = build_view_table(house, camera)
    rng = np.random.default_rng(0)
    pairs = 4096
    viewers = poses[rng.integers(0, len(poses), pairs)]
    nodes = np.argwhere(house.walkable)
    others = nodes[rng.integers(0, len(nodes), pairs)]
    sem0, dep0 = table.lookup(viewers)

    def composite() -> None:
        sem, dep = sem0.copy(), dep0.copy()
        composite_robots(sem, dep, viewers, others, sprites)

    seconds = _median_seconds(composite, repeats)
    gather = _median_seconds(lambda: table.lookup(viewers), repeats)
    print(f"composite: {pairs / seconds / 1e3:.0f} k pairs/s ({pairs} random pairs in {seconds * 1e3:.1f} ms, "
          f"including the copy); cache gather {pairs / gather / 1e3:.0f} k views/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
