"""The Gymnasium face: one robot alone in a house; check_env, registration, wrappers, bad input."""

from __future__ import annotations

import re

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers import FlattenObservation, RecordEpisodeStatistics
from gymnasium.wrappers.vector import RecordEpisodeStatistics as VectorRecordEpisodeStatistics

import envs  # noqa: F401  (registers the splits)
from envs.language import Vocabulary
from envs.faces.parallel import parallel_env
from envs.faces.single import FollowNetEnv

from helpers import RESET_KEYS, fixture_split, per_split
from helpers import registered as load_or_skip

SPLIT = fixture_split()
VOCAB = Vocabulary.from_corpus(d.text for d in SPLIT.directions.values())


def make(**kw) -> FollowNetEnv:
    return FollowNetEnv(SPLIT, vocabulary=VOCAB, **kw)


def test_check_env_on_the_fixture_split():
    check_env(make(render_mode="rgb_array"), skip_render_check=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", per_split())
def test_gymnasium_make_and_check_env_on_every_split(name):
    load_or_skip(name)
    env = gymnasium.make(f"FollowNet/{name}")
    check_env(env.unwrapped)
    obs, info = env.reset(seed=3)  # through make's wrappers too
    assert env.observation_space.contains(obs) and isinstance(info["direction"], str)


def test_reset_info_names_the_split_and_matches_the_pettingzoo_face():
    _, info = gymnasium.make("FollowNet/paper-novel-v0").reset(seed=0)
    assert RESET_KEYS == set(info) and info["split"] == "paper-novel-v0"
    _, infos = parallel_env(SPLIT, vocabulary=VOCAB).reset(seed=0)
    _, info = make().reset(seed=0)
    assert set(info) == set(infos["robot_0"]) and info["split"] == SPLIT.name


def test_reset_is_reproducible_and_the_robot_is_alone():
    a, b = make(), make()
    oa, ia = a.reset(seed=11)
    ob, ib = b.reset(seed=11)
    assert ia == ib and all((oa[k] == ob[k]).all() for k in oa)
    assert a.engine.robots == 1


def test_episode_plays_to_termination_with_the_right_return():
    env = make()
    obs, info = env.reset(options={"episode": 0})  # d0 from (1, 0) east: straight to (1, 5)
    assert info["episode_id"] == 0 and info["direction_id"] == "d0"
    rewards = []
    for _ in range(5):
        obs, r, term, trunc, info = env.step(1)
        rewards.append(r)
    assert rewards == pytest.approx([0, 0, 0.05, 0.05, 1.0])
    assert term and not trunc and info["episode_stats"]["outcome"] == "full"
    with pytest.raises(ValueError, match="robot_0: step\\(\\) after its episode ended"):
        env.step(1)


@pytest.mark.parametrize("value", [3, -1, 0.5, float("nan"), True])
def test_bad_actions(value):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"action of robot_0 must be .*, got {re.escape(repr(value))}$"):
        env.step(value)


def test_flatten_observation_wrapper():
    env = FlattenObservation(make())
    obs, _ = env.reset(seed=0)
    assert obs.shape == (32 * 32 * 2 + 64,) and env.observation_space.contains(obs)


def test_truncation_at_the_step_limit():
    env = make(step_limit=4)
    env.reset(seed=0)
    out = [env.step(0)[3] for _ in range(4)]
    assert out == [False, False, False, True]


def test_gymnasium_record_episode_statistics_over_several_episodes():
    """Gymnasium's ``RecordEpisodeStatistics`` (``stats_key="episode"``) on the registered env: the
    split index is ``episode_id``, so the wrapper's ``info["episode"]`` is its own and agrees with
    the env's ``episode_stats``."""
    env = RecordEpisodeStatistics(gymnasium.make("FollowNet/paper-novel-v0"))
    _, info = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(3):
        assert isinstance(info["episode_id"], int) and "episode" not in info
        while True:
            _, _, term, trunc, info = env.step(int(rng.integers(0, 3)))
            if term or trunc:
                break
        stats = info["episode_stats"]
        assert info["episode"]["l"] == stats["steps"] and info["episode"]["r"] == pytest.approx(stats["return"])
        _, info = env.reset()
    assert env.episode_count == 3


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_sync_vector_env_of_two_envs_under_the_vector_episode_statistics_wrapper(mode):
    """CleanRL's set-up: ``SyncVectorEnv`` of ``gymnasium.make`` envs in the vector
    ``RecordEpisodeStatistics``. Step limits 20 and 21 make one env's reset (whose info carries the
    split index) fall on the other's episode end in both autoreset modes; every end is recorded."""
    vec = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make("FollowNet/paper-novel-v0", step_limit=20),
                                          lambda: gymnasium.make("FollowNet/paper-novel-v0", step_limit=21)],
                                         autoreset_mode=mode)
    env = VectorRecordEpisodeStatistics(vec)
    _, first = env.reset(seed=0)
    rng = np.random.default_rng(0)
    length = np.zeros(2, dtype=np.int64)  # steps of each env's current episode
    resetting = np.zeros(2, dtype=bool)  # NEXT_STEP: this step only resets the env
    ends = 0
    for _ in range(100):
        _, _, term, trunc, infos = env.step(rng.integers(0, 3, size=2))
        length[~resetting] += 1
        done = term | trunc
        if done.any():
            assert (infos["_episode"] == done).all()
            assert (infos["episode"]["l"][done] == length[done]).all(), (infos["episode"]["l"], length)
            ends += int(done.sum())
        length[done] = 0
        resetting = done if mode == AutoresetMode.NEXT_STEP else np.zeros(2, dtype=bool)
    assert ends >= 8 and env.episode_count == ends
    assert "episode" not in first and first["_episode_id"].all()


@pytest.mark.parametrize("options, message", [
    ({"episod": 3}, r"unknown option\(s\) 'episod'; accepted: 'episode'"),
    ({"episode": 0, "round": 1}, r"unknown option\(s\) 'round'; accepted: 'episode'"),
    ({"episode": "x"}, r"options\['episode'\] must be an integer .*got str 'x'"),
    ({"episode": 1.0}, r"options\['episode'\] must be an integer .*got float 1\.0"),
    ({"episode": True}, r"options\['episode'\] must be an integer .*got bool True"),
    ({"episode": 99}, r"options\['episode'\] = 99 is out of range: split '.*' has \d+ episodes"),
    ([("episode", 0)], r"options must be a dict or None, got list"),
])
def test_reset_refuses_unknown_options_and_bad_indices(options, message):
    with pytest.raises(ValueError, match=message):
        make().reset(options=options)


def test_reset_takes_numpy_integer_episode_indices():
    import numpy as np

    assert make().reset(options={"episode": np.int64(2)})[1]["episode_id"] == SPLIT.episodes[2].index


def test_human_mode_renders_at_reset_and_at_every_step(monkeypatch):
    calls = []
    monkeypatch.setattr(FollowNetEnv, "render", lambda self: calls.append(self.render_mode))
    env = make(render_mode="human")
    env.reset(seed=0)
    assert calls == ["human"]
    env.step(0)
    env.step(1)
    assert calls == ["human"] * 3
    quiet = make(render_mode="rgb_array")  # rgb_array renders only when asked
    quiet.reset(seed=0)
    quiet.step(0)
    assert calls == ["human"] * 3



def _draws(env, first_seed=None, n=8):
    return [env.reset(seed=first_seed if i == 0 else None)[1]["episode_id"] for i in range(n)]


@pytest.mark.parametrize("read", ["np_random_seed", "np_random", None])
def test_an_unseeded_env_draws_the_split_seeded_episodes_whatever_is_read_first(read):
    want = _draws(make(), first_seed=SPLIT.seed)
    env = make()
    if read is not None:
        getattr(env.unwrapped, read)  # Gymnasium would seed a generator still None here from OS entropy
    assert _draws(env) == want
    assert env.np_random_seed == SPLIT.seed


def test_reset_with_a_seed_still_reseeds():
    env = make()
    assert env.np_random_seed == SPLIT.seed
    assert _draws(env, first_seed=11) == _draws(make(), first_seed=11) and env.np_random_seed == 11
    assert _draws(make(), first_seed=11) != _draws(make(), first_seed=SPLIT.seed)  # the seed is not ignored


def test_gymnasium_make_spec_states_the_split_step_limit():
    split = load_or_skip("paper-novel-v0")
    assert gymnasium.spec("FollowNet/paper-novel-v0").max_episode_steps == split.step_limit
    env = gymnasium.make("FollowNet/paper-novel-v0")
    assert env.spec.max_episode_steps == split.step_limit
    env.reset(seed=0)
    for t in range(1, split.step_limit + 1):  # turning in place never terminates
        _, _, term, trunc, info = env.step(0)
        assert not term and trunc == (t == split.step_limit)
    assert info["episode_stats"]["steps"] == split.step_limit  # the env truncated, not only the TimeLimit


def test_gymnasium_make_step_limit_truncates_inside_the_env_with_episode_stats():
    env = gymnasium.make("FollowNet/paper-novel-v0", step_limit=5)
    env.reset(seed=0)
    out = [env.step(0) for _ in range(5)]
    assert [o[3] for o in out] == [False] * 4 + [True]
    assert out[-1][4]["episode_stats"]["steps"] == 5


def test_a_step_limit_below_one_is_refused():
    with pytest.raises(ValueError, match=r"FollowNetEnv: step_limit must be an integer in \[1, 1,048,576\], got int 0"):
        make(step_limit=0)


def test_a_refused_reset_leaves_the_generator_as_it_was():
    """Bad options are refused before ``reset(seed=...)`` reseeds: the draws that follow are those of
    an env that never saw the refused call."""
    def draws(refuse: bool) -> list[int]:
        env = make()
        env.reset(seed=0)
        if refuse:
            with pytest.raises(ValueError, match="unknown option"):
                env.reset(seed=99, options={"episod": 1})
        return [env.reset()[1]["episode_id"] for _ in range(5)]

    assert draws(refuse=True) == draws(refuse=False)


def test_numeric_infos_batch_in_gymnasiums_vector_env_and_the_text_is_a_method():
    from envs.faces.common import NUMERIC_INFO

    env = make(info="numeric")
    _, info = env.reset(seed=0)
    infos = [info]
    done = False
    while not done:
        _, _, term, trunc, info = env.step(1)
        infos.append(info)
        done = term or trunc
    assert all(tuple(i) == NUMERIC_INFO and all(type(v) in (int, float) for v in i.values()) for i in infos)
    assert infos[0]["active"] == 1 and infos[-1]["active"] == 0 and infos[-1]["outcome"] in (0, 1, 2)
    stats = env.episode_stats()
    assert (stats["episode_id"], stats["steps"], stats["return"]) == (
        infos[-1]["episode_id"], infos[-1]["steps"], infos[-1]["return"])
    assert env.direction_text() == SPLIT.directions[stats["direction_id"]].text
    vector = gymnasium.vector.SyncVectorEnv([lambda: make(info="numeric")] * 2)
    vector.reset(seed=0)
    for _ in range(30):  # through autoresets: the same keys every step, batched as int and float arrays
        _, _, _, _, batched = vector.step(np.ones(2, dtype=np.int64))
        assert {k for k in batched if not k.startswith("_")} == set(NUMERIC_INFO)
        assert batched["return"].dtype == np.float64 and batched["episode_id"].dtype == np.int64
    with pytest.raises(ValueError, match="FollowNetEnv: info must be one of"):
        make(info="text")
    with pytest.raises(ValueError, match="no episode yet"):
        make().episode_stats()
