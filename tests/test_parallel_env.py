"""The PettingZoo face: PettingZoo's own test battery, registry, bad input, state, wrappers, SuperSuit."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from envs import testing
from envs.faces import parallel
from envs.faces.common import NUMERIC_INFO
from envs.language import Vocabulary

from helpers import RESET_KEYS, fixture_split, split_names
from helpers import registered as load_or_skip

SPLIT = fixture_split()
VOCAB = Vocabulary.from_corpus(d.text for d in SPLIT.directions.values())


def test_pettingzoo_battery_on_the_fixture_split():
    testing.check_env(SPLIT, robots=(1, 3), vocabulary=VOCAB)


def test_registry_make_parallel_and_aec():
    import pettingzoo

    import envs

    name = "gen-train-v0"
    load_or_skip(name)
    par = pettingzoo.make("parallel", f"FollowNet/{name}", robots=2)
    assert isinstance(par, parallel.FollowNetParallelEnv) and par.possible_agents == ["robot_0", "robot_1"]
    aec = envs.make("aec", f"FollowNet/{name}", robots=2)
    aec.reset(seed=0)
    assert aec.agent_selection == "robot_0"


def test_every_split_is_registered_without_loading_it():
    import gymnasium
    import pettingzoo

    import envs  # noqa: F401

    for name in split_names():
        assert f"FollowNet/{name}" in gymnasium.registry
        assert f"FollowNet/{name}" in pettingzoo.parallel_registry
        assert f"FollowNet/{name}" in pettingzoo.aec_registry


def make(robots=3, **kw):
    return parallel.parallel_env(SPLIT, robots=robots, vocabulary=VOCAB, **kw)


def test_agents_leave_when_their_episode_ends_and_spaces_are_cached():
    env = make(max_cycles=5)
    obs, infos = env.reset(seed=0)
    assert env.agents == ["robot_0", "robot_1", "robot_2"]
    assert all(infos[a]["direction"] in {d.text for d in SPLIT.directions.values()} for a in env.agents)
    assert env.observation_space("robot_1") is env.observation_space("robot_1")
    assert env.action_space("robot_2") is env.action_space("robot_2")
    for t in range(5):
        obs, rew, term, trunc, infos = env.step({a: 0 for a in env.agents})  # spinning never reaches a goal
    assert all(trunc.values()) and env.agents == []
    assert infos["robot_0"]["episode_stats"]["steps"] == 5
    assert infos["robot_0"]["episode_stats"]["outcome"] == "none"
    assert "episode" not in infos["robot_0"]["episode_stats"] and infos["robot_0"]["episode_stats"]["episode_id"] >= 0




def test_reset_infos_hold_the_evaluators_keys_and_the_split_name():
    env = parallel.parallel_env("paper-novel-v0")
    _, infos = env.reset(seed=0)
    assert infos and all(RESET_KEYS == set(info) for info in infos.values())
    assert {info["split"] for info in infos.values()} == {"paper-novel-v0"}
    assert all(info["house"] == env.split.episodes[info["episode_id"]].house for info in infos.values())


def test_a_finished_robot_stops_blocking():
    # round 0 of the fixture split with 3 robots: episodes 0 (d0 from (1, 0) east), 1 (d1 from (1, 1) north),
    # 2 (d2 from (2, 3) west)
    env = make()
    env.reset(options={"round": 0})
    assert env.engine.episode[:3].tolist() == [0, 1, 2]
    # robot_1 goes north to (0, 1), turns west and reaches its goal (0, 0): it leaves
    for acts in ({"robot_0": 0, "robot_1": 1, "robot_2": 0}, {"robot_0": 2, "robot_1": 0, "robot_2": 0}):
        env.step(acts)
    obs, rew, term, trunc, infos = env.step({"robot_0": 0, "robot_1": 1, "robot_2": 0})
    assert term["robot_1"] and rew["robot_1"] == 1.0 and "robot_1" not in env.agents
    assert env.engine.holder(0, (0, 0)) == -1


@pytest.mark.parametrize("actions, message", [
    ({"robot_0": 3, "robot_1": 1, "robot_2": 1}, r"robot_0.*got 3"),
    ({"robot_0": 1, "robot_1": 0.5, "robot_2": 1}, r"robot_1.*0\.5"),
    ({"robot_0": 1, "robot_1": 1, "robot_2": float("nan")}, r"robot_2.*nan"),
    ({"robot_0": True, "robot_1": 1, "robot_2": 1}, r"robot_0.*True"),
    ({"robot_0": 1, "robot_1": 1, "robot_2": 1, "robot_9": 1}, r"unknown robot id 'robot_9'"),
    ({"robot_0": 1, "robot_2": 1}, r"missing action for robot_1"),
])
def test_bad_input_names_the_robot_and_value(actions, message):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(actions)


def test_actions_for_finished_robots_are_ignored():
    env = make()
    env.reset(options={"round": 0})  # episodes 0, 1, 2: robot_0 walks east to its goal in 5 forwards
    for _ in range(5):
        env.step({a: 1 for a in env.agents})
    assert env.agents == ["robot_1", "robot_2"] and env.finished("robot_0")
    pose = env.engine.pose[0].copy()
    env.step({"robot_0": 7, "robot_1": 0, "robot_2": 0})  # robot_0 is done: its action is not even read
    assert (env.engine.pose[0] == pose).all()
    done = make(robots=1, max_cycles=2)
    done.reset(seed=0)
    done.step({"robot_0": 0})
    done.step({"robot_0": 0})
    assert done.agents == [] and done.step({"robot_0": 1}) == ({}, {}, {}, {}, {})  # as black_death steps it


@pytest.mark.parametrize("finished", ["leave", "stay"])
@pytest.mark.parametrize("info", ["full", "numeric"])
def test_pettingzoos_parallel_api_test_passes_in_every_mode(finished, info):
    from pettingzoo.test import parallel_api_test

    parallel_api_test(make(finished=finished, info=info), num_cycles=200)


def test_finished_stay_keeps_a_fixed_agent_set_until_the_rounds_last_robot():
    env = make(finished="stay")
    obs, _ = env.reset(options={"round": 0})
    agents = list(env.agents)
    for t in range(1, SPLIT.step_limit + 1):
        obs, rewards, terms, truncs, infos = env.step({a: 1 for a in env.agents})
        if t < SPLIT.step_limit:
            assert env.agents == agents and set(obs) == set(agents)  # nobody leaves early
            assert not any(terms.values()) and not any(truncs.values())  # the flags wait (black death)
        if t == 5:
            assert rewards["robot_0"] == 1.0 and "episode_stats" in infos["robot_0"]  # its last step
            assert env.finished("robot_0") and not env.finished("robot_1")
        if 5 < t < SPLIT.step_limit:
            assert rewards["robot_0"] == 0.0 and infos["robot_0"] == {}
            assert all(not value.any() for value in obs["robot_0"].values())  # a zero observation
    assert env.agents == []
    assert terms == {"robot_0": True, "robot_1": False, "robot_2": False}  # each robot's own flags at the end
    assert truncs == {"robot_0": False, "robot_1": True, "robot_2": True}
    assert env.episode_stats("robot_0")["outcome"] == "full" and env.episode_stats("robot_0")["steps"] == 5


def test_numeric_infos_have_the_same_keys_and_numbers_only_at_every_step():
    full, numeric = make(), make(info="numeric", finished="stay")
    _, given = full.reset(options={"round": 0})
    _, infos = numeric.reset(options={"round": 0})
    seen = [infos]
    while numeric.agents:
        seen.append(numeric.step({a: 1 for a in numeric.agents})[4])
    for step in seen:
        assert set(step) == {"robot_0", "robot_1", "robot_2"}
        for info in step.values():
            assert tuple(info) == NUMERIC_INFO
            assert all(type(v) in (int, float) for v in info.values()), info
    assert [s["robot_0"]["active"] for s in seen[:7]] == [1, 1, 1, 1, 1, 0, 0]
    assert seen[5]["robot_0"]["outcome"] == 2 and seen[4]["robot_0"]["outcome"] == -1
    assert seen[-1]["robot_1"]["steps"] == SPLIT.step_limit
    for a in numeric.possible_agents:
        stats = numeric.episode_stats(a)
        assert stats["episode_id"] == seen[-1][a]["episode_id"] == given[a]["episode_id"]
        assert numeric.direction_text(a) == given[a]["direction"]
        assert list(SPLIT.directions)[seen[-1][a]["direction_index"]] == given[a]["direction_id"]
        assert stats["return"] == seen[-1][a]["return"] and stats["bumps"] == seen[-1][a]["bumps"]
    with pytest.raises(ValueError, match="finished must be one of"):
        make(finished="linger")
    with pytest.raises(ValueError, match="parallel_env: info must be one of"):
        make(info="strings")


def test_supersuits_vector_env_runs_on_the_fixed_agent_set():
    ss = pytest.importorskip("supersuit")
    env = ss.pettingzoo_env_to_vec_env_v1(make(finished="stay", info="numeric"))
    env = ss.concat_vec_envs_v1(env, 2, num_cpus=0, base_class="gymnasium")
    env.reset(seed=0)
    for _ in range(100):  # forward: in round 0 robot_0 ends at step 5, its companions at 12
        obs, rewards, terms, truncs, infos = env.step(np.ones(env.num_envs, dtype=np.int64))
    assert obs["semantic"].shape[0] == env.num_envs == 6
    leaving = ss.pettingzoo_env_to_vec_env_v1(make())  # the default: robots leave, SuperSuit refuses
    leaving.reset(seed=0)
    with pytest.raises(AssertionError, match="varying numbers of active agents"):
        for _ in range(100):
            leaving.step(np.ones(3, dtype=np.int64))  # forward: robot_0 of round 0 ends at step 5


def test_integral_float_actions_are_accepted():
    env, twin = make(robots=1), make(robots=1)
    env.reset(seed=0)
    twin.reset(seed=0)
    heading = int(env.engine.pose[0, 2])
    env.step({"robot_0": 2.0})  # an integral float is the action it equals: a right turn
    twin.step({"robot_0": 2})
    assert int(env.engine.pose[0, 2]) == (heading + 1) % 4
    for action in (np.int8(1), np.float32(0.0), 1.0):
        env.step({"robot_0": action})
        twin.step({"robot_0": int(action)})
        assert (env.engine.pose == twin.engine.pose).all(), action


def test_state_shows_robots_and_privileged_waypoints():
    env = make()
    env.reset(options={"round": 0})
    s = env.state()
    assert env.state_space.contains(s) and s.shape == (3, 6, 6)
    assert s[1, 0, 3] == 1 and s[1, 0, 4] == 2  # robot_0 at (1, 0) heading east
    assert s[1, 1, 3] == 2 and s[1, 1, 4] == 1
    assert s[2, 0, 1] == 0 and s[1, 0, 1] == 1  # the lamp node is not walkable
    assert s[1, 3, 5] & 1 and s[0, 0, 5] & 2 and s[2, 2, 5] & 4  # next waypoints of robots 0, 1, 2
    assert s[0, 3, 2] & 2  # a wall east of (0, 3)


def test_rgb_render_is_the_house_from_above_with_each_robot_on_its_node():
    from envs.world.topdown import ROBOT_COLOR, background, topdown

    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    env.step({agent: 1 for agent in env.agents})
    image = env.render()
    house = env.engine.houses[int(env.engine.slot_house[0])]
    rows, cols = house.grid_shape
    assert image.shape == (rows * 24, cols * 24, 3) and image.dtype == np.uint8
    poses = env.engine.pose[: env.engine.robots].tolist()
    paths = [env.engine.path[b, : env.engine.steps[b] + 1].tolist() for b in range(env.engine.robots)]
    assert np.array_equal(image, topdown(house, robots=poses, paths=paths))
    assert not np.array_equal(image, background(house))
    for r, c, _ in poses:  # each robot's triangle is drawn inside its own node
        assert (image[r * 24:(r + 1) * 24, c * 24:(c + 1) * 24] == ROBOT_COLOR).all(-1).any(), (r, c)


def test_flatten_wrapper_and_supersuit_vector_env():
    import supersuit as ss
    from pettingzoo.utils.wrappers import BlackDeathParallelV4, FlattenObservationParallelV1

    flat = FlattenObservationParallelV1(make())
    obs, _ = flat.reset(seed=0)
    assert obs["robot_0"].shape == (32 * 32 * 2 + 64,)
    # agents leave when their episode ends; SuperSuit's Markov vector env needs a fixed agent set,
    # which PettingZoo's black-death wrapper provides (it needs Box observations: flatten first)
    vec = ss.pettingzoo_env_to_vec_env_v1(BlackDeathParallelV4(FlattenObservationParallelV1(make())))
    vec = ss.concat_vec_envs_v1(vec, 2, num_cpus=0, base_class="gymnasium")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (6, 2112)
    rng = np.random.default_rng(0)
    total, ends = 0.0, 0
    for _ in range(300):
        obs, rew, term, trunc, _ = vec.step(rng.choice(3, size=6, p=[0.2, 0.6, 0.2]))
        total += float(rew.sum())
        ends += int((term | trunc).sum())
    assert ends >= 6 * (300 // 12) - 6  # every house restarts at least every 12 steps
    assert total > 0  # random robots in this tiny house do reach waypoints


def test_plain_supersuit_vector_env_runs_while_all_robots_live():
    import supersuit as ss

    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(make(max_cycles=4)), 2, num_cpus=0, base_class="gymnasium")
    obs, _ = vec.reset(seed=0)
    assert obs["semantic"].shape == (6, 32, 32)
    for _ in range(12):  # spinning robots all truncate together at 4 steps: the Markov env is happy
        obs, rew, term, trunc, _ = vec.step(np.zeros(6, dtype=np.int64))
    assert obs["instruction"].shape == (6, 64)


def test_module_docstring_is_the_environment_page():
    doc = parallel.__doc__
    for heading in ("## Observations", "## Actions", "## Rewards", "## Arguments", "## Version history", "## State"):
        assert heading in doc
    for name in split_names():
        assert f"``{name}``" in doc


def test_human_render_draws_a_figure():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = make(render_mode="human")
        env.reset(seed=0)
        assert env.render() is None
        assert env._figure is not None
        env.close()


@pytest.mark.parametrize("options, message", [
    ({"episode": 5}, r"unknown option\(s\) 'episode'; accepted: 'round'"),
    ({"round": "x"}, r"options\['round'\] must be an integer .*got str 'x'"),
    ({"round": 0.0}, r"options\['round'\] must be an integer .*got float 0\.0"),
    ({"round": 99}, r"options\['round'\] = 99 is out of range: split '.*' has \d+ rounds of up to 3 robots"),
    ("round", r"options must be a dict or None, got str 'round'"),
])
def test_reset_refuses_unknown_options_and_bad_rounds(options, message):
    with pytest.raises(ValueError, match=message):
        make().reset(seed=0, options=options)


def test_reset_ignores_only_pettingzoos_signature_probe():
    env = make()
    env.reset(seed=0, options={"options": 1})  # what api_test / parallel_api_test pass
    assert env.agents
    with pytest.raises(ValueError, match=r"unknown option\(s\) 'rounds'"):
        env.reset(seed=0, options={"options": 1, "rounds": 2})


def test_random_resets_draw_full_rounds_and_num_rounds_reaches_every_episode():
    env = parallel.parallel_env("paper-novel-v0", robots=4)
    rounds = env.split.rounds(4)
    assert env.num_rounds == len(rounds)
    short = [e.index for r in rounds if len(r) < 4 for e in r]
    # the figure the docstring states: episodes only a {"round": i} reset plays
    assert len(short) == 8 and len(env.split.episodes) == 100
    assert "8 of paper-novel-v0's 100 episodes with 4 robots" in " ".join(parallel.__doc__.split())
    for seed in range(40):
        _, infos = env.reset(seed=seed)
        assert len(env.agents) == 4 and not {info["episode_id"] for info in infos.values()} & set(short)
    played = []
    for i in range(env.num_rounds):
        _, infos = env.reset(options={"round": np.int64(i)})
        played += [info["episode_id"] for info in infos.values()]
    assert sorted(played) == sorted(e.index for e in env.split.episodes)
    with pytest.raises(AttributeError):
        env.num_rounds = 3  # read-only


def test_a_refused_reset_leaves_the_generator_as_it_was():
    """Bad options are refused before ``reset(seed=...)`` reseeds the round generator."""
    def draws(refuse: bool) -> list[int]:
        env = make()
        env.reset(seed=0)
        if refuse:
            with pytest.raises(ValueError, match="unknown option"):
                env.reset(seed=99, options={"episode": 1})
        return [env.reset()[1] and env.round for _ in range(5)]

    assert draws(refuse=True) == draws(refuse=False)


def test_playing_every_round_in_turn_gives_each_round_a_fresh_start():
    """The docstring's loop over rounds: a short round after a long one (a robot idle) in another house
    must not look up the idle robot's old pose in the new house (it raised IndexError, or gave a
    wrong view), and each round starts as it does in a new env."""
    import envs

    env = envs.parallel_env("paper-novel-v0", robots=2)
    houses = set()
    for i in range(env.num_rounds):
        obs, infos = env.reset(options={"round": i})
        fresh, _ = envs.parallel_env("paper-novel-v0", robots=2).reset(options={"round": i})
        assert obs.keys() == fresh.keys() and all((obs[a][k] == fresh[a][k]).all() for a in obs for k in obs[a]), i
        houses.add(next(iter(infos.values()))["house"])
        while env.agents:
            env.step({a: 1 for a in env.agents})
    assert len(houses) == 2 and any(len(r) < 2 for r in env.split.rounds(2))


@pytest.mark.parametrize("make, message", [
    (lambda: envs_module().batched_env(SPLIT, houses="3", vocabulary=VOCAB), "batched_env: houses must be an integer in [1, 1,048,576], got str '3'"),
    (lambda: envs_module().batched_env(SPLIT, robots=2.5, vocabulary=VOCAB), "batched_env: robots must be an integer in [1, 1,048,576], got float 2.5"),
    (lambda: envs_module().batched_env(SPLIT, seed=-1, vocabulary=VOCAB), "batched_env: seed must be a non-negative integer or None, got int -1"),
    (lambda: envs_module().batched_env(SPLIT, vocabulary=VOCAB).reset(seed="x"), "BatchedEnv.reset(): seed must be a non-negative integer"),
    (lambda: parallel.parallel_env(SPLIT, robots=True, vocabulary=VOCAB), "parallel_env: robots must be an integer in [1, 1,048,576], got bool True"),
    (lambda: parallel.parallel_env(SPLIT, max_cycles=2.0, vocabulary=VOCAB), "parallel_env: max_cycles must be an integer"),
    (lambda: parallel.parallel_env(SPLIT, vocabulary=VOCAB).reset(seed=1.5), "FollowNetParallelEnv.reset(): seed must be a non-negative integer or None, got float 1.5"),
])
def test_counts_and_seeds_of_every_face_are_checked_by_type(make, message):
    """int() would have turned 2.5 robots into 2 and True into 1 without a word."""
    with pytest.raises(ValueError) as error:
        make()
    assert str(error.value).startswith(message)


def envs_module():
    import envs

    return envs
