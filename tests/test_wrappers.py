"""envs.wrappers: observations with a channel axis, one-hot classes or one flat vector, on both faces."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from envs import wrappers as W
from envs.faces.parallel import parallel_env
from envs.faces.single import FollowNetEnv
from envs.language import Vocabulary
from envs.world.catalog import NUM_CLASSES
from helpers import fixture_split

SPLIT = fixture_split()
VOCAB = Vocabulary.from_corpus(d.text for d in SPLIT.directions.values())


def single(**kw):
    return FollowNetEnv(SPLIT, vocabulary=VOCAB, **kw)


def robots(**kw):
    return parallel_env(SPLIT, robots=3, vocabulary=VOCAB, **kw)


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")  # a wrapper is what is checked
@pytest.mark.parametrize("wrapper", [W.ChannelAxis, W.OneHotSemantic, W.FlatObservation])
def test_gymnasiums_checker_passes_on_every_wrapper(wrapper):
    check_env(wrapper(single()), skip_render_check=True)


@pytest.mark.parametrize("wrapper", [W.ParallelChannelAxis, W.ParallelOneHotSemantic, W.ParallelFlatObservation])
@pytest.mark.parametrize("finished", ["leave", "stay"])
def test_pettingzoos_parallel_api_test_passes_on_every_wrapper(wrapper, finished):
    parallel_api_test(wrapper(robots(finished=finished)), num_cycles=100)


def test_the_transforms_keep_what_the_robot_sees():
    plain = single()
    raw, _ = plain.reset(seed=3)
    channel, _ = W.ChannelAxis(single()).reset(seed=3)
    hot, _ = W.OneHotSemantic(single()).reset(seed=3)
    flat_env = W.FlatObservation(single())
    flat, _ = flat_env.reset(seed=3)
    assert channel["semantic"].shape == (1, *raw["semantic"].shape) and (channel["depth"][0] == raw["depth"]).all()
    assert hot["semantic"].shape == (NUM_CLASSES, *raw["semantic"].shape) and hot["semantic"].dtype == np.uint8
    assert (hot["semantic"].sum(0) == 1).all() and (hot["semantic"].argmax(0) == raw["semantic"]).all()
    assert flat.dtype == np.float32 and flat.shape == flat_env.observation_space.shape
    back = W.unflatten(flat, plain.observation_space)
    assert all(np.array_equal(back[k], raw[k]) for k in raw) and back["semantic"].dtype == np.uint8
    with pytest.raises(TypeError, match="ChannelAxis wraps a FollowNet env"):
        W.ChannelAxis(W.FlatObservation(single()))


def test_supersuits_black_death_runs_on_the_flat_parallel_env():
    ss = pytest.importorskip("supersuit")
    env = ss.black_death_v3(W.ParallelFlatObservation(robots()))
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec.reset(seed=0)
    for _ in range(60):  # forward: in round 0 robot_0 ends at step 5, its companions at 12
        obs, *_ = vec.step(np.ones(3, dtype=np.int64))
    assert obs.shape == (3, *env.observation_space("robot_0").shape)
