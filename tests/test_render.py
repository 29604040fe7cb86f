"""The raycaster against geometry worked out by hand: walls, a couch, a door, heading rotation."""

from __future__ import annotations

import numpy as np
import pytest

from envs.world.catalog import CEILING, CEILING_HEIGHT, CLASS_ID, DOOR_FRAME, DOOR_HEIGHT, FLOOR, ROBOT, ROBOT_RADIUS, WALL
from envs.world.house import House
from envs.world.render import Camera, raycast, render_views, robot_box

CAM = Camera()
U, V = CAM.image_plane()
MID = CAM.width // 2  # with an even width, columns MID - 1 and MID straddle the optical axis


def room(rows: int, cols: int, furniture=(), **extra) -> House:
    return House.from_dict({
        "schema_version": 1, "name": "test", "grid_shape": [rows, cols],
        "rooms": [{"key": "A", "name": "study", "type": "study"}],
        "room_map": ["A" * cols] * rows, "furniture": list(furniture), **extra,
    })


def expected_structure(distance: float) -> np.ndarray:
    """Class per image row of a column looking at a full-height wall ``distance`` m ahead in an empty room."""
    z_at_wall = CAM.z + V * distance
    return np.where(z_at_wall > CEILING_HEIGHT, CEILING, np.where(z_at_wall < 0, FLOOR, WALL))


def test_camera_geometry():
    assert U.shape == (32,) and V.shape == (32,)
    assert U[0] == pytest.approx(-31 / 32) and U[-1] == pytest.approx(31 / 32)  # tan(45 deg) = 1
    assert V[0] == pytest.approx(31 / 32)  # square pixels, top row looks up
    assert np.allclose(np.diff(U), 2 / 32) and np.allclose(np.diff(V), -2 / 32)


def test_wall_three_nodes_ahead():
    # Robot at node (3, 1): y = 3.5. Facing north, nodes (2, 1), (1, 1), (0, 1) lie ahead and the wall is
    # the north boundary y = 0, 3.5 m from the camera. A wall perpendicular to the optical axis has the
    # same z-depth in every pixel that sees it.
    house = room(4, 3)
    semantic, depth = render_views(house, np.array([[3, 1, 0], [2, 1, 0]]))
    assert semantic.dtype == np.uint8 and depth.dtype == np.float32 and semantic.shape == (2, 32, 32)
    for k, distance in enumerate((3.5, 2.5)):
        centre = semantic[k, :, MID]
        assert centre.tolist() == expected_structure(distance).tolist()
        assert np.all(depth[k, centre == WALL, MID] == np.float32(distance))
        floor_rows = centre == FLOOR
        assert np.allclose(depth[k, floor_rows, MID], -CAM.z / V[floor_rows], rtol=1e-6)
    # Three nodes ahead at 3.5 m: the wall spans rows where 1 + 3.5 v lies in [0, 2.5].
    assert (semantic[0, :, MID] == WALL).sum() == np.sum((V >= -1 / 3.5) & (V <= 1.5 / 3.5))


def test_low_couch_hides_the_wall_only_below_its_top():
    # Camera at (1.5, 5.5) facing north; couch front face y = 2.9 (2.6 m), back y = 2.0 (3.5 m),
    # height 0.8; far wall y = 0 (5.5 m).
    couch = {"kind": "couch", "footprint": [0.5, 2.0, 2.5, 2.9], "height": 0.8}
    house = room(6, 3, [couch])
    semantic, depth, index = render_views(house, np.array([[5, 1, 0]]), instances=True)
    near, far, wall, h = 2.6, 3.5, 5.5, 0.8
    expect_cls, expect_depth = [], []
    for v in V:
        if v > (CEILING_HEIGHT - CAM.z) / wall:
            expect_cls.append(CEILING), expect_depth.append((CEILING_HEIGHT - CAM.z) / v)
        elif CAM.z + v * far >= h:  # passes above the couch's back edge: the wall shows
            expect_cls.append(WALL), expect_depth.append(wall)
        elif CAM.z + v * near > h:  # enters above the top, leaves below it: the top face
            expect_cls.append(CLASS_ID["couch"]), expect_depth.append((h - CAM.z) / v)
        elif CAM.z + v * near >= 0:  # the front face
            expect_cls.append(CLASS_ID["couch"]), expect_depth.append(near)
        else:
            expect_cls.append(FLOOR), expect_depth.append(-CAM.z / v)
    for col in (MID - 1, MID):
        assert semantic[0, :, col].tolist() == expect_cls
        assert np.allclose(depth[0, :, col], expect_depth, rtol=1e-6)
    cls = np.array(expect_cls)
    couch_rows = np.nonzero(cls == CLASS_ID["couch"])[0]
    wall_rows = np.nonzero(cls == WALL)[0]
    # Wall right above the couch, couch below it, and both faces are seen.
    assert wall_rows.max() + 1 == couch_rows.min()
    assert (np.array(expect_depth)[couch_rows] < far).all() and (np.array(expect_depth)[couch_rows] == near).any()
    assert set(np.unique(index[0, :, MID])) == {-1, 0}
    assert (index[0] == 0).sum() == (semantic[0] == CLASS_ID["couch"]).sum()


def test_tall_box_is_seen_on_its_side_not_its_top():
    # A 1.9 m fridge is taller than the camera: no top face, and it hides the wall up to z = 1.9.
    fridge = {"kind": "fridge", "footprint": [0.5, 1.0, 2.5, 2.0], "height": 1.9}
    semantic, depth = render_views(room(4, 3, [fridge]), np.array([[3, 1, 0]]))
    centre = semantic[0, :, MID]
    z_front = CAM.z + V * 1.5
    # Above the fridge the ray goes on to the north wall 3.5 m away (or the ceiling before it).
    above = expected_structure(3.5)
    expect = np.where(z_front > 1.9, above, np.where(z_front >= 0, CLASS_ID["fridge"], FLOOR))
    assert centre.tolist() == expect.tolist()
    assert np.all(depth[0, centre == CLASS_ID["fridge"], MID] == np.float32(1.5))


def test_door_shows_the_room_beyond_and_the_frame_above():
    # Room A rows 0-2, room B rows 3-5, a door on the edge (2, 1)-(3, 1) at y = 3. Camera at (1.5, 5.5)
    # facing north: the door plane is 2.5 m away, the far wall of room A (y = 0) 5.5 m away.
    house = House.from_dict({
        "schema_version": 1, "name": "door", "grid_shape": [6, 3],
        "rooms": [{"key": "A", "name": "study", "type": "study"}, {"key": "B", "name": "hall", "type": "hallway"}],
        "room_map": ["AAA", "AAA", "AAA", "BBB", "BBB", "BBB"],
        "doors": [{"cells": [[2, 1], [3, 1]]}],
    })
    semantic, depth = render_views(house, np.array([[5, 1, 0]]))
    centre, d = semantic[0, :, MID], depth[0, :, MID]
    z_door = CAM.z + V * 2.5
    frame = (z_door >= DOOR_HEIGHT) & (z_door <= CEILING_HEIGHT)
    assert frame.any() and (centre[frame] == DOOR_FRAME).all() and np.all(d[frame] == np.float32(2.5))
    below = (z_door >= 0) & (z_door < DOOR_HEIGHT)
    assert (d[below] > 2.5).all()  # everything under the lintel is beyond the door
    # Under the lintel the ray goes on into room A as if there were no wall: its ceiling, its far
    # wall (5.5 m) and its floor.
    assert centre[below].tolist() == expected_structure(5.5)[below].tolist()
    assert {FLOOR, WALL, CEILING} <= set(centre[below].tolist())
    assert np.all(d[below & (centre == WALL)] == np.float32(5.5))
    # Beside the opening (a column aimed at x < 1 at the door plane) there is plain wall at 2.5 m.
    col = int(np.nonzero(1.5 + U * 2.5 < 0.9)[0].max())
    assert (semantic[0, below, col] == WALL).all()
    # An open-plan opening (kind "open") has no frame: the same column sees the ceiling beyond.
    open_house = House.from_dict({**house.to_dict(), "doors": [{"cells": [[2, 1], [3, 1]], "kind": "open"}]})
    semantic_open, _ = render_views(open_house, np.array([[5, 1, 0]]))
    assert DOOR_FRAME not in semantic_open[0, :, MID].tolist()


def test_four_right_turns_give_back_the_view_and_a_symmetric_room_looks_the_same_every_way():
    corners = ((0.25, 0.25), (2.25, 0.25), (0.25, 2.25), (2.25, 2.25))  # binary-exact, symmetric
    plants = [{"kind": "plant", "footprint": [x, y, x + 0.5, y + 0.5]} for x, y in corners]
    square = room(3, 3, plants)
    sem, dep = render_views(square, np.array([[1, 1, h] for h in range(4)]))
    for h in range(1, 4):
        assert np.array_equal(sem[h], sem[0]) and np.array_equal(dep[h], dep[0])
    # An asymmetric house: turning right four times (heading + 4) gives back the same view bit for bit.
    odd = room(4, 6, [{"kind": "couch", "footprint": [3.0, 0.0, 5.0, 0.9]}])
    start = np.array([[2, 1, 1]])
    sem0, dep0 = render_views(odd, start)
    pose = start.copy()
    views = []
    for _ in range(4):
        pose[:, 2] += 1
        views.append(render_views(odd, pose))
    assert np.array_equal(views[-1][0], sem0) and np.array_equal(views[-1][1], dep0)
    assert not np.array_equal(views[0][0], sem0)  # the intermediate headings do differ


def test_each_heading_faces_its_own_wall_at_its_distance_and_the_couch_only_east():
    # Robot at node (0, 1) of a 4 x 6 room: (x, y) = (1.5, 0.5). The walls are 0.5 m north (y = 0),
    # 4.5 m east (x = 6), 3.5 m south (y = 4) and 1.5 m west (x = 0). A couch (x 4.0-5.0, y 0-1,
    # height 0.8) stands on the line of sight east, its west face 2.5 m away.
    couch = {"kind": "couch", "footprint": [4.0, 0.0, 5.0, 1.0], "height": 0.8}
    house = room(4, 6, [couch])
    semantic, depth = render_views(house, np.array([[0, 1, h] for h in range(4)]))
    for h, distance in enumerate((0.5, 4.5, 3.5, 1.5)):
        centre = semantic[h, :, MID]
        walls = centre == WALL
        assert walls.any() and np.all(depth[h, walls, MID] == np.float32(distance)), h
        up = V > 0  # above the camera: nothing of the 0.8 m couch, the wall behind it
        assert centre[up].tolist() == expected_structure(distance)[up].tolist(), h
    sofa = CLASS_ID["couch"]
    east = semantic[1, :, MID]
    assert (east == sofa).any() and np.all(depth[1, east == sofa, MID] == np.float32(2.5))
    assert not (semantic[[0, 2, 3]] == sofa).any()  # north, south and west never see it


def test_robot_box_is_renderable_and_depth_is_clipped():
    house = room(6, 3)
    walls, lintels = house.wall_segments, house.lintel_segments
    # A robot 2 m ahead of the camera at (1.5, 5.5) facing north stands at (1.5, 3.5).
    box = np.array([robot_box(1.5, 3.5)])
    sem, dep, idx = raycast(np.array([[1.5, 5.5]]), np.array([0]), CAM, walls, lintels, box, np.array([ROBOT]))
    front = 2.0 - ROBOT_RADIUS
    z_front = CAM.z + V * front
    side = (z_front >= 0) & (z_front <= 0.8)  # rows seeing the front face; above it the top face shows
    assert side.any() and (sem[0, side, MID] == ROBOT).all()
    assert np.all(dep[0, side, MID] == np.float32(front))
    top = (z_front > 0.8) & (CAM.z + V * (2.0 + ROBOT_RADIUS) < 0.8)
    assert top.any() and (sem[0, top, MID] == ROBOT).all() and (dep[0, top, MID] > front).all()
    assert (idx[0][sem[0] == ROBOT] == 0).all()
    short = Camera(max_depth=2.0)
    _, clipped = render_views(house, np.array([[5, 1, 0]]), short)
    assert clipped.max() == np.float32(2.0)


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="hfov"):
        Camera(hfov=180.0)
    with pytest.raises(ValueError, match=r"poses must be an int array \[N, 3\]"):
        render_views(room(2, 2), np.array([1, 1, 0]))
