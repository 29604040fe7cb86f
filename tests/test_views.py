"""View cache, robot compositing and visibility queries."""

from __future__ import annotations

import gc
import weakref

import numpy as np
import pytest

from envs.world.catalog import CLASS_ID, ROBOT, ROBOT_HEIGHT, ROBOT_RADIUS
from envs.world.house import House
from envs.world.render import Camera, raycast, render_views, robot_box
from envs.world.views import (
    RobotSprites, all_poses, cached_view_table, composite_robots, robot_sprites, view_table, visible_furniture,
)

CAM = Camera()
U, V = CAM.image_plane()
MID = CAM.width // 2

# Room A (rows 0-3) above room B (rows 4-6); a door between (3, 1) and (4, 1). A plant in A at the
# north wall in front of column 1, a plant in B in the south-east corner.
TWO_ROOMS = {
    "schema_version": 1, "name": "two", "grid_shape": [7, 4],
    "rooms": [{"key": "A", "name": "study", "type": "study"}, {"key": "B", "name": "hall", "type": "hallway"}],
    "room_map": ["AAAA", "AAAA", "AAAA", "AAAA", "BBBB", "BBBB", "BBBB"],
    "doors": [{"cells": [[3, 1], [4, 1]]}],
    "furniture": [
        {"kind": "plant", "footprint": [1.25, 0.0, 1.75, 0.5]},
        {"kind": "plant", "footprint": [3.25, 6.25, 3.75, 6.75]},
    ],
}


@pytest.fixture(scope="module")
def house() -> House:
    return House.from_dict(TWO_ROOMS)


def test_table_layout_and_cached_view_equals_fresh_render(house):
    table = view_table(house)
    assert table.semantic.shape == (7, 4, 4, 32, 32) and table.semantic.dtype == np.uint8
    assert table.depth.shape == (7, 4, 4, 32, 32) and table.depth.dtype == np.float32
    assert table.semantic.flags.c_contiguous and not table.semantic.flags.writeable
    assert table.house_name == "two" and table.camera == CAM
    assert table.nbytes >= table.semantic.nbytes + table.depth.nbytes
    assert view_table(house) is table  # memoised
    poses = all_poses(house)
    assert len(poses) == 4 * int(house.walkable.sum())
    sem, dep = render_views(house, poses)
    assert np.array_equal(table.semantic[poses[:, 0], poses[:, 1], poses[:, 2]], sem)
    assert np.array_equal(table.depth[poses[:, 0], poses[:, 1], poses[:, 2]], dep)
    # Nodes covered by furniture are not walkable and hold zeros.
    assert not house.walkable[6, 3] and not table.depth[6, 3].any()
    got_sem, got_dep = table.lookup(np.array([[5, 1, 0]]))
    assert np.array_equal(got_sem[0], sem[(poses == [5, 1, 0]).all(1)][0]) and got_dep.flags.writeable


def test_memo_is_per_house_object_and_camera():
    a, b = House.from_dict(TWO_ROOMS), House.from_dict(TWO_ROOMS)
    ta = view_table(a)
    assert cached_view_table(b) is None and view_table(b) is not ta
    small = Camera(width=8, height=6)
    assert view_table(a, small).semantic.shape == (7, 4, 4, 6, 8)
    assert view_table(a) is ta
    ref = weakref.ref(a)
    del a, ta
    gc.collect()
    assert ref() is None  # the memo holds houses weakly, so it does not keep them (or grow) forever


def test_robot_two_metres_ahead_is_composited_at_its_depth(house):
    table = view_table(house)
    sprites = robot_sprites(CAM)
    viewer = np.array([[5, 1, 0]])  # room B, facing north through the door
    sem, dep = table.lookup(np.concatenate([viewer, viewer]))
    sem, dep = sem.copy(), dep.copy()
    drawn = composite_robots(sem, dep, viewer, np.array([[3, 1]]), sprites)  # 2 nodes ahead, in the doorway
    assert drawn == 1
    front = 2.0 - ROBOT_RADIUS
    z_front = CAM.z + V * front
    side = (z_front >= 0) & (z_front <= ROBOT_HEIGHT)
    assert (sem[0, side, MID] == ROBOT).all() and np.all(dep[0, side, MID] == np.float32(front))
    assert not (sem[1] == ROBOT).any()  # view 1 had no pair
    # Only pixels where the robot is nearer changed, and it matches a full render with a robot box.
    geo_walls, geo_lintels = house.wall_segments, house.lintel_segments
    boxes = np.array([(*f.footprint, f.height) for f in house.furniture] + [robot_box(1.5, 3.5)])
    classes = np.array([CLASS_ID["plant"], CLASS_ID["plant"], ROBOT])
    ref_sem, ref_dep, _ = raycast(np.array([[1.5, 5.5]]), np.array([0]), CAM, geo_walls, geo_lintels, boxes, classes)
    assert np.array_equal(sem[0], ref_sem[0])
    assert np.allclose(dep[0], ref_dep[0], atol=1e-5)


def test_robot_behind_a_wall_or_behind_the_viewer_is_not_composited(house):
    table = view_table(house)
    sprites = robot_sprites(CAM)
    # Viewer in room B at (5, 3) facing north: the wall y = 4 is 1.5 m ahead; a robot at (2, 3) in room
    # A is straight ahead beyond it (and outside the door's view).
    viewers = np.array([[5, 3, 0], [5, 1, 0], [5, 1, 1]])
    others = np.array([[2, 3], [6, 1], [6, 1]])  # behind the wall, behind the viewer, beside-right (f = 0 at 90 deg)
    sem, dep = table.lookup(viewers)
    before_sem, before_dep = sem.copy(), dep.copy()
    assert sprites.visible[3, sprites.reach]  # the sprite itself would be visible 3 m ahead
    composite_robots(sem, dep, viewers, others, sprites)
    assert np.array_equal(sem, before_sem) and np.array_equal(dep, before_dep)
    assert not (sem == ROBOT).any()


def test_several_robots_in_one_view_occlude_each_other(house):
    table = view_table(house)
    sprites = robot_sprites(CAM)
    viewer = np.array([5, 1, 0])
    sem, dep = table.lookup(viewer[None])
    sem, dep = sem.copy(), dep.copy()
    # Two robots straight ahead at 1 m and 2 m, both drawn onto view 0; the near one hides the far one.
    composite_robots(sem, dep, np.stack([viewer, viewer]), np.array([[3, 1], [4, 1]]), sprites,
                     view_index=np.array([0, 0]))
    near_front = 1.0 - ROBOT_RADIUS
    side = (CAM.z + V * near_front >= 0) & (CAM.z + V * near_front <= ROBOT_HEIGHT)
    assert np.all(dep[0, side, MID] == np.float32(near_front)) and (sem[0, side, MID] == ROBOT).all()
    # Same result whichever order the pairs come in.
    sem2, dep2 = table.lookup(viewer[None])
    sem2, dep2 = sem2.copy(), dep2.copy()
    composite_robots(sem2, dep2, np.stack([viewer, viewer]), np.array([[4, 1], [3, 1]]), sprites,
                     view_index=np.array([0, 0]))
    assert np.array_equal(sem, sem2) and np.array_equal(dep, dep2)


def test_sprite_offsets_follow_the_heading():
    sprites = RobotSprites(CAM, reach=3)
    assert sprites.mask.shape == (4, 7, 32, 32)
    # Facing east from (2, 2): (2, 4) is 2 forward, (3, 3) is 1 forward and 1 to the right.
    f, l = sprites.offsets(np.array([[2, 2, 1], [2, 2, 1], [2, 2, 3]]), np.array([[2, 4], [3, 3], [3, 1]]))
    assert f.tolist() == [2, 1, 1] and l.tolist() == [0, 1, -1]
    # A robot one node ahead and one to the right shows up in the right half of the image only.
    cols = np.nonzero(sprites.mask[1, 1 + 3].any(axis=0))[0]
    assert cols.size and cols.min() >= MID
    # Beside the viewer (f = 0) nothing is visible at 90 degrees, but it is at 150 degrees.
    assert not sprites.visible[0].any()
    assert RobotSprites(Camera(hfov=150.0), reach=1).visible[0, 2]
    with pytest.raises(ValueError, match="reach"):
        RobotSprites(CAM, reach=0)


def test_visible_furniture_sees_the_plant_in_front_not_the_one_behind_a_wall(house):
    poses = np.array([
        [2, 1, 0],  # room A facing north: plant 0 straight ahead
        [2, 1, 2],  # room A facing south: room B's plant is behind the wall (the door is at column 1,
                    # plant 1 is in the far corner of B at column 3, hidden by the wall beside the door)
        [5, 3, 2],  # room B facing south: plant 1 right ahead, plant 0 behind the wall at its back
        [5, 1, 0],  # room B facing north through the door: plant 0 beyond the door
    ])
    fresh = visible_furniture(House.from_dict(TWO_ROOMS), poses)  # no table: renders these poses
    assert fresh == [{0}, set(), {1}, {0}]
    view_table(house)
    assert visible_furniture(house, poses) == fresh  # table path gives the same answer
    # A huge threshold hides everything; pixel counts are honest.
    assert visible_furniture(house, poses[:1], min_pixels=32 * 32 + 1) == [set()]
    _, _, idx = render_views(house, poses[:1], instances=True)
    n = int((idx == 0).sum())
    assert visible_furniture(house, poses[:1], min_pixels=n) == [{0}]
    assert visible_furniture(house, poses[:1], min_pixels=n + 1) == [set()]
