"""The top-down picture: size, room colours, walls, doors, robots, paths and the PNG command."""

from __future__ import annotations

import numpy as np
import pytest

from envs.world.catalog import CLASS_COLORS, CLASS_ID, ROOM_COLORS
from envs.world.house import House
from envs.world.topdown import FRAME_COLOR, ROBOT_COLOR, WALL_COLOR, background, main, topdown

HOUSE = {
    "schema_version": 1, "name": "pic", "grid_shape": [4, 6],
    "rooms": [{"key": "K", "name": "kitchen", "type": "kitchen"}, {"key": "G", "name": "gym", "type": "gym"}],
    "room_map": ["KKKGGG", "KKKGGG", "KKKGGG", "KKK..."],
    "doors": [{"cells": [[1, 2], [1, 3]]}],
    "furniture": [{"kind": "fridge", "footprint": [0.0, 3.0, 0.8, 3.7]}],
}
S = 20


@pytest.fixture(scope="module")
def house() -> House:
    return House.from_dict(HOUSE)


def px(image, x: float, y: float):
    """Pixel at metric (x, y)."""
    return tuple(int(v) for v in image[int(y * S), int(x * S)])


def test_shape_room_colours_walls_and_doors(house):
    image = topdown(house, scale=S, labels=False)
    assert image.shape == (4 * S, 6 * S, 3) and image.dtype == np.uint8
    # Interior points off the grid lines carry their room's colour; outside is white.
    assert px(image, 1.3, 2.3) == ROOM_COLORS["kitchen"]
    assert px(image, 4.3, 0.3) == ROOM_COLORS["gym"]
    assert px(image, 4.5, 3.5) == (255, 255, 255)
    assert px(image, 0.4, 3.35) == CLASS_COLORS[CLASS_ID["fridge"]]
    # Wall between kitchen and gym at x = 3 except the door on row 1 (y in [1, 2]).
    assert px(image, 3.0, 0.5) == WALL_COLOR
    assert px(image, 3.0, 2.5) == WALL_COLOR
    assert px(image, 3.0, 1.5) != WALL_COLOR  # the door is a gap
    assert px(image, 3.0, 1.0) == FRAME_COLOR and px(image, 3.0, 1.99) == FRAME_COLOR
    # The labelled picture is the same size and writes text inside the rooms.
    labelled = topdown(house, scale=S)
    assert labelled.shape == image.shape
    assert (labelled != image).any(axis=2).sum() > 20


def test_robots_and_paths_are_drawn_on_a_copy(house):
    before = background(house, S, False).copy()
    image = topdown(house, robots=[(2, 1, 0)], paths=[[(0, 4), (1, 4), (2, 4)]], scale=S, labels=False)
    assert (background(house, S, False) == before).all()  # the cache is untouched
    # The triangle points north: filled just ahead of the centre, empty just behind the corners' line.
    assert px(image, 1.5, 2.5 - 0.3) == ROBOT_COLOR
    assert px(image, 1.5, 2.5 + 0.42) != ROBOT_COLOR
    east = topdown(house, robots=[(2, 1, 1)], scale=S, labels=False)
    assert px(east, 1.5 + 0.3, 2.5) == ROBOT_COLOR and px(east, 1.5 - 0.42, 2.5) != ROBOT_COLOR
    # A path through node centres (column 4, rows 0..2) crosses x = 4.5 at y = 1.0.
    assert px(image, 4.5, 1.0) != px(before, 4.5, 1.0)
    assert px(image, 4.1, 1.0) == px(before, 4.1, 1.0)
    tinted = topdown(house, highlight=[{(0, 0)}], scale=S, labels=False)
    assert px(tinted, 0.5, 0.5) != ROOM_COLORS["kitchen"] and px(tinted, 1.5, 0.5) == ROOM_COLORS["kitchen"]


def test_command_writes_a_png(house, tmp_path, capsys):
    path = tmp_path / "pic.json"
    house.save(path)
    out = tmp_path / "pic.png"
    assert main([str(path), "-o", str(out), "--scale", "8"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    assert matplotlib.image.imread(str(out)).shape[:2] == (32, 48)
    assert "wrote" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["no-such-house"])
    with pytest.raises(ValueError, match="scale"):
        topdown(house, scale=2)


def test_command_draws_a_generated_house_by_the_name_its_split_gives_it(tmp_path, capsys):
    from envs.tasks.splits import load_split

    split = load_split("gen-unseen-v0")
    name = sorted(split.houses)[0]
    rows, cols = split.houses[name].grid_shape
    out = tmp_path / "gen.png"
    assert main([name, "-o", str(out), "--scale", "5", "--no-labels"]) == 0
    import matplotlib.image

    assert matplotlib.image.imread(str(out)).shape[:2] == (rows * 5, cols * 5)
    assert name in capsys.readouterr().out


def test_command_names_what_is_available_for_an_unknown_house(capsys):
    with pytest.raises(SystemExit):
        main(["gen-train-house99"])
    error = capsys.readouterr().err
    assert "unknown house 'gen-train-house99'; did you mean" in error
    assert "shipped: paper-house1, paper-house2" in error and "gen-train-house0..7" in error


def test_command_creates_the_output_folders(house, tmp_path, capsys):
    path = tmp_path / "pic.json"
    house.save(path)
    out = tmp_path / "missing" / "dir" / "x.png"
    assert main([str(path), "-o", str(out), "--scale", "8"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out}" in capsys.readouterr().out
