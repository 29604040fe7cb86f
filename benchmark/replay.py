"""``python -m benchmark replay RUN EPISODE [-o FILE.gif]``: an animated GIF of one recorded episode.

``RUN`` is a run folder (holding ``episodes.jsonl`` or ``episodes.jsonl.gz``) or an episode log;
``EPISODE`` the split's episode index. Each frame shows the top-down map (:func:`envs.world.topdown.topdown`)
with the waypoint regions tinted, the path so far and the robot, the robot's semantic and depth
views re-rendered at that pose (:func:`envs.world.render.render_views`: the record's path is enough; other
robots of the round are not in the record, so they are not drawn), and the direction's text.
"""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.records import RecordError, read_records

__all__ = ["find_record", "main", "replay"]


def _log_of(run: Path) -> Path:
    if run.is_file():
        return run
    for name in ("episodes.jsonl", "episodes.jsonl.gz"):
        if (run / name).exists():
            return run / name
    raise RecordError(f"{run}: no episodes.jsonl or episodes.jsonl.gz here")


def find_record(run: str | Path, episode: int) -> dict[str, Any]:
    """The record of ``episode`` in the run folder or log ``run``."""
    log = _log_of(Path(run))
    for record in read_records(log):
        if record["episode"] == int(episode):
            return record
    raise RecordError(f"{log}: no record of episode {episode}")


def _world(record: dict[str, Any]) -> tuple[Any, list]:
    """The record's house and its direction's waypoint regions (from the split, else shipped houses)."""
    try:
        from envs.tasks.splits import load_split

        split = load_split(record["split"])
        house = split.houses[record["house"]]
        regions = [sorted(r) for r in split.directions[record["direction"]].waypoints]
        return house, regions
    except (KeyError, ValueError, FileNotFoundError):
        from envs.world.house import load_house

        return load_house(record["house"]), []


def replay(record: dict[str, Any], out: str | Path, fps: int = 4, house: Any = None, regions: list | None = None) -> Path:
    """Write the GIF of one record to ``out`` at ``fps`` frames (steps) per second; returns the path."""
    if not 1 <= fps <= 100:
        raise ValueError(f"fps must be from 1 to 100 (a GIF frame lasts a whole number of "
                         f"hundredths of a second), got {fps!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from envs.world.catalog import CLASS_COLORS
    from envs.world.render import Camera, render_views
    from envs.world.topdown import topdown

    if house is None:
        house, regions = _world(record)
    regions = regions or []
    path = np.asarray(record["path"], dtype=np.int64)
    camera = Camera()
    semantic, depth = render_views(house, path, camera)
    palette = np.asarray(CLASS_COLORS, dtype=np.uint8)
    scale = max(8, min(24, 480 // max(house.grid_shape)))

    fig = plt.figure(figsize=(9, 4.2), dpi=60)
    grid = fig.add_gridspec(2, 3, height_ratios=[5, 1])
    ax_map, ax_sem, ax_dep = (fig.add_subplot(grid[0, i]) for i in range(3))
    ax_text = fig.add_subplot(grid[1, :])
    for ax in (ax_map, ax_sem, ax_dep, ax_text):
        ax.axis("off")
    reached = record["reached"]
    parts = [record["text"]]
    if "shown" in record:  # a run under a language control (benchmark.controls)
        parts.append(f"[language control {record['language']}: the agent was shown] {record['shown']}")
    ax_text.text(0, 0.5, "\n".join(line for part in parts for line in textwrap.wrap(part, 120)), fontsize=8,
                 va="center")
    im_map = ax_map.imshow(topdown(house, robots=[path[0]], highlight=regions, scale=scale))
    im_sem = ax_sem.imshow(palette[semantic[0]])
    im_dep = ax_dep.imshow(depth[0], cmap="gray_r", vmin=0, vmax=camera.max_depth)
    ax_sem.set_title("semantic", fontsize=8)
    ax_dep.set_title("depth", fontsize=8)
    title = fig.suptitle("", fontsize=9)

    def frame(t: int) -> None:
        im_map.set_data(topdown(house, robots=[path[t]], paths=[path[: t + 1]], highlight=regions, scale=scale))
        im_sem.set_data(palette[semantic[t]])
        im_dep.set_data(depth[t])
        done = sum(1 for r in reached if r is not None and r <= t)
        title.set_text(f"{record['agent']} on {record['split']}, episode {record['episode']}: step {t}/{record['steps']}, "
                       f"waypoints {done}/{record['waypoints']} ({record['outcome']} at the end)")

    fig.tight_layout()
    # Each frame drawn once, into the canvas, and the GIF written by Pillow as matplotlib's
    # PillowWriter writes it (opaque frames as RGB, which quantise better): FuncAnimation.save drew
    # the whole figure about three times a frame, which made a 120-step episode take about a minute.
    images = []
    for t in range(len(path)):
        frame(t)
        fig.canvas.draw()
        images.append(Image.fromarray(np.ascontiguousarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])))
    plt.close(fig)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(out, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """The ``python -m benchmark replay`` command line."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m benchmark replay", description=__doc__.splitlines()[0])
    parser.add_argument("run", help="run folder or episodes.jsonl[.gz]")
    parser.add_argument("episode", type=int, help="episode index")
    parser.add_argument("-o", "--out", default=None, help="GIF path (default RUN/replay-<episode>.gif)")
    parser.add_argument("--fps", type=int, default=4, help="frames (steps) per second of the GIF (default: 4)")
    args = parser.parse_args(argv)
    if not 1 <= args.fps <= 100:
        parser.error(f"--fps must be from 1 to 100, got {args.fps}")
    try:
        record = find_record(args.run, args.episode)
    except RecordError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    run = Path(args.run)
    folder = run if run.is_dir() else run.parent
    out = Path(args.out) if args.out else folder / f"replay-{args.episode}.gif"
    print(replay(record, out, fps=args.fps))
    return 0
