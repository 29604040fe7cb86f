"""The batched VectorEnv against the contract of docs/architecture.md, on the fixture split."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import RecordEpisodeStatistics

from envs.faces.batched import batched_env
from envs.language import Vocabulary
from envs.world.views import view_table

from helpers import fixture_split


def make(houses=2, robots=3, mode="train", seed=0, step_limit=12, **kw):
    split = fixture_split(step_limit=step_limit)
    vocab = Vocabulary.from_corpus(d.text for d in split.directions.values())
    return batched_env(split, houses=houses, robots=robots, seed=seed, mode=mode, vocabulary=vocab, **kw)


def test_contract_shapes_spaces_and_metadata():
    env = make()
    assert env.num_envs == 6
    assert env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP == env.autoreset_mode  # as SyncVectorEnv names it
    obs, infos = env.reset()
    assert obs["semantic"].shape == (6, 32, 32) and obs["semantic"].dtype == np.uint8
    assert obs["depth"].shape == (6, 32, 32) and obs["depth"].dtype == np.float32
    assert obs["instruction"].shape == (6, 64) and obs["instruction"].dtype == np.int64
    assert env.observation_space.contains(obs)
    assert infos["robot_id"].tolist() == ["h0/robot_0", "h0/robot_1", "h0/robot_2", "h1/robot_0", "h1/robot_1", "h1/robot_2"]
    assert infos["active"].all() and infos["episode_start"].all()
    assert set(infos["episode_id"].tolist()) <= set(range(6))
    texts = {d.text for d in env.split.directions.values()}
    assert all(t in texts for t in infos["direction"])
    assert infos["split"].tolist() == [env.split.name] * 6  # as the other faces' info["split"]
    # the same arrays at every step, so read-only: a consumer cannot corrupt the next infos through them
    assert not infos["split"].flags.writeable and not infos["robot_id"].flags.writeable
    # robots of one house start on distinct nodes
    poses = env.engine.pose.reshape(2, 3, 3)
    for k in range(2):
        assert len({tuple(p[:2]) for p in poses[k]}) == 3


def test_train_mode_autoresets_same_step_with_final_obs_and_info():
    env = make(step_limit=6)
    obs, infos = env.reset(seed=5)
    rng = np.random.default_rng(0)
    ends = 0
    for t in range(40):
        prev_episode = infos["episode_id"].copy()
        actions = rng.integers(0, 3, size=env.num_envs)
        obs, reward, term, trunc, infos = env.step(actions)
        assert env.observation_space.contains(obs)
        done = term | trunc
        assert (infos["_final_obs"] == done).all() and (infos["_final_info"] == done).all()
        if done.any():
            ends += int(done.sum())
            fi = infos["final_info"]
            for b in np.nonzero(done)[0]:
                assert fi["episode_id"][b] == prev_episode[b]
                assert fi["steps"][b] <= 6 and len(fi["path"][b]) == fi["steps"][b] + 1
                assert fi["outcome"][b] in ("full", "partial", "none")
                assert (fi["outcome"][b] == "full") == bool(term[b])
                # final obs is the view from the final pose; obs is the first of the next episode
                r, c, h = fi["path"][b][-1]
                static = view_table(env.engine.houses[0]).semantic[r, c, h]
                plain = infos["final_obs"]["semantic"][b] != 13  # draw-over pixels aside
                assert (infos["final_obs"]["semantic"][b][plain] == static[plain]).mean() > 0.5
                if infos["active"][b]:
                    assert infos["episode_start"][b]
        assert (infos["episode_start"] == (done & infos["active"])).all()
    assert ends >= 6  # every robot hits the 6-step limit at least once


def test_inactive_slots_get_blank_obs_and_ignore_actions():
    env = make(houses=1, robots=3, mode="eval", step_limit=6)
    obs, infos = env.reset()
    assert infos["active"].all()  # the fixture's 6 episodes fill two rounds of 3
    rng = np.random.default_rng(0)
    for _ in range(100):  # play until a slot goes idle: an early finisher, or every slot once the rounds run out
        obs, reward, term, trunc, infos = env.step(rng.integers(0, 3, size=env.num_envs))
        if not infos["active"].all():
            break
    idle = ~infos["active"]
    assert idle.any()
    assert not obs["semantic"][idle].any() and not obs["depth"][idle].any() and not obs["instruction"][idle].any()
    assert (infos["episode_id"][idle] == -1).all()
    poses = env.engine.pose.copy()
    obs, reward, term, trunc, infos = env.step(np.where(idle, 7, 1))  # an idle slot's action is not even checked
    assert (reward[idle] == 0).all() and not (term | trunc)[idle].any()
    assert (env.engine.pose[idle] == poses[idle]).all()


def test_bad_actions_name_the_robot():
    env = make()
    env.reset()
    acts = np.ones(6, dtype=np.int64)
    acts[4] = 3
    with pytest.raises(ValueError, match=r"h1/robot_1.*got 3"):
        env.step(acts)
    with pytest.raises(ValueError, match=r"h0/robot_0.*nan"):
        env.step(np.array([np.nan, 1, 1, 1, 1, 1]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.ones(5, dtype=np.int64))
    fresh = make()
    with pytest.raises(ValueError, match="reset"):
        fresh.step(np.ones(6, dtype=np.int64))


def test_eval_mode_plays_every_episode_exactly_once():
    for houses, robots in [(1, 1), (1, 3), (2, 2), (4, 3)]:
        env = make(houses=houses, robots=robots, mode="eval", step_limit=8)
        split = env.split
        obs, infos = env.reset()
        played = []
        rng = np.random.default_rng(1)
        started = [int(x) for x in infos["episode_id"][infos["active"]]]
        for t in range(1000):
            if env.done:
                break
            obs, reward, term, trunc, infos = env.step(rng.integers(0, 3, size=env.num_envs))
            done = term | trunc
            played += infos["final_info"]["episode_id"][done].tolist() if done.any() else []
            started += infos["episode_id"][infos["episode_start"]].tolist()
        assert env.done
        assert sorted(played) == sorted(e.index for e in split.episodes), (houses, robots)
        assert sorted(started) == sorted(played)
        assert not infos["active"].any()
        assert env.rounds_played == len(split.rounds(robots))


def test_eval_rounds_keep_their_companions():
    env = make(houses=1, robots=3, mode="eval", step_limit=3)
    _, infos = env.reset()
    first = env.split.rounds(3)[0]
    assert infos["episode_id"][: len(first)].tolist() == [e.index for e in first]


def test_same_seed_same_run_and_different_seed_differs():
    def run(seed):
        env = make(seed=seed)
        obs, _ = env.reset()
        rng = np.random.default_rng(9)
        out = [obs["semantic"].copy()]
        for _ in range(30):
            obs, r, te, tr, info = env.step(rng.integers(0, 3, size=env.num_envs))
            out.append(obs["semantic"].copy())
            out.append(info["episode_id"].copy())
        return out

    a, b, c = run(1), run(1), run(2)
    assert all((x == y).all() for x, y in zip(a, b))
    assert not all((x == y).all() for x, y in zip(a, c))


def test_copy_false_reuses_buffers():
    env = make(copy=False)
    o1, _ = env.reset()
    o2, *_ = env.step(np.ones(6, dtype=np.int64))
    assert o1["semantic"] is o2["semantic"]
    env2 = make()
    p1, _ = env2.reset()
    p2, *_ = env2.step(np.ones(6, dtype=np.int64))
    assert not np.shares_memory(p1["semantic"], p2["semantic"])


def test_solo_robot_is_identical_alone_or_batched_with_255_houses():
    """A robot alone in its house: same trajectory and observations in a 1-house and a 256-house env."""
    alone = make(houses=1, robots=1, mode="eval", step_limit=12)
    crowd = make(houses=256, robots=1, mode="eval", step_limit=12)
    oa, ia = alone.reset()
    oc, ic = crowd.reset()
    rng = np.random.default_rng(4)
    for t in range(12):
        for key in oa:
            assert (oa[key][0] == oc[key][0]).all()
        assert ia["episode_id"][0] == ic["episode_id"][0]
        a = rng.integers(0, 3, size=crowd.num_envs)
        oa, ra, ta, ua, ia = alone.step(a[:1])
        oc, rc, tc, uc, ic = crowd.step(a)
        assert (ra[0], ta[0], ua[0]) == (rc[0], tc[0], uc[0])
        if ta[0] or ua[0]:
            assert np.array_equal(ia["final_info"]["path"][0], ic["final_info"]["path"][0])
            for key in oa:
                assert (ia["final_obs"][key][0] == ic["final_obs"][key][0]).all()
            break
        assert (alone.engine.pose[0] == crowd.engine.pose[0]).all()
    else:
        raise AssertionError("the episode should end within its 12-step limit")


@pytest.mark.slow
def test_eval_mode_plays_every_episode_of_a_real_split_exactly_once():
    from helpers import registered as load_or_skip

    split = load_or_skip("gen-unseen-v0")
    env = batched_env(split, houses=16, robots=3, mode="eval")
    obs, infos = env.reset()
    rng = np.random.default_rng(0)
    played = []
    while not env.done:
        obs, reward, term, trunc, infos = env.step(rng.integers(0, 3, size=env.num_envs))
        played += infos["final_info"]["episode_id"][infos["_final_info"]].tolist()
        assert env.observation_space.contains(obs)
    assert sorted(played) == sorted(e.index for e in split.episodes)


def test_gymnasium_record_episode_statistics_matches_final_info_for_slots_never_idle():
    """CleanRL-style code wraps the env in Gymnasium's vector ``RecordEpisodeStatistics``, which adds
    ``infos["episode"]`` and refuses infos that already hold that key (no info key is ``episode``).
    For a slot that was never idle its ``r`` / ``l`` are the episode's ``final_info`` return / steps."""
    env = RecordEpisodeStatistics(make(houses=2, robots=3, step_limit=6))
    _, infos = env.reset(seed=3)
    idle = ~infos["active"]  # per slot: idle at some step since its last episode ended
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(60):
        _, _, term, trunc, infos = env.step(rng.integers(0, 3, size=env.num_envs))
        done = term | trunc
        if done.any():
            stats, final = infos["episode"], infos["final_info"]
            assert (infos["_episode"] == done).all()
            for b in np.flatnonzero(done & ~idle):
                assert stats["r"][b] == pytest.approx(final["return"][b]), b
                assert stats["l"][b] == final["steps"][b], b
                checked += 1
            idle[done] = False
        idle |= ~infos["active"]
    assert checked >= 30  # several episode ends of every slot


def test_idle_steps_count_into_the_next_episode_of_a_generic_statistics_wrapper():
    """An idle slot steps with reward 0, neither terminated nor truncated: Gymnasium's wrapper adds its
    idle steps to the slot's next episode (``l`` too large, ``r`` right); ``final_info`` stays exact."""
    env = RecordEpisodeStatistics(make(houses=1, robots=3, mode="eval", step_limit=6))
    env.reset()
    assert [[e.index for e in r] for r in env.unwrapped.split.rounds(3)] == [[0, 1, 2], [3, 4, 5]]
    extra = {}  # episode -> the wrapper's length minus the episode's steps
    while not env.unwrapped.done:
        _, reward, term, trunc, infos = env.step(np.ones(env.num_envs, dtype=np.int64))
        idle = ~infos["active"] & ~(term | trunc)
        assert (reward[idle] == 0).all()
        for b in np.flatnonzero(term | trunc):
            final = infos["final_info"]
            assert infos["episode"]["r"][b] == pytest.approx(final["return"][b])
            extra[int(final["episode_id"][b])] = int(infos["episode"]["l"][b] - final["steps"][b])
    # Slot 0: forward x 5 ends episode 0 at step 5; it idles one step until its companions are
    # truncated at 6, then plays episode 3, whose recorded length counts that idle step.
    assert extra == {0: 0, 1: 0, 2: 0, 3: 1, 4: 0, 5: 0}, extra


def test_reset_takes_no_options_and_refuses_a_reset_mask():
    env = make()
    _, infos = env.reset(seed=0)
    episodes = infos["episode_id"].copy()
    mask = np.zeros(env.num_envs, dtype=bool)
    mask[0] = True
    with pytest.raises(ValueError, match=r"options\['reset_mask'\] is not supported: autoreset is SAME_STEP.*"
                                         r"partial reset is not offered"):
        env.reset(options={"reset_mask": mask})
    with pytest.raises(ValueError, match=r"unknown option\(s\) 'episode'; accepted: none"):
        env.reset(options={"episode": 0})
    assert (env._infos()["episode_id"] == episodes).all()  # a refused reset changed nothing
    env.reset(options={})  # no options at all is fine


def test_dict_actions_are_refused_with_the_slot_order():
    env = make()
    env.reset()
    with pytest.raises(ValueError, match=r"actions must be an int array \[6\] in slot order "
                                         r"\(slot b is robot infos\['robot_id'\]\[b\]: slot 0 is 'h0/robot_0'\).*"
                                         r"keys 'h0/robot_0'"):
        env.step({"h0/robot_0": 1})


def _episodes(env, resets=3, steps=20):
    out = [env.reset()[1]["episode_id"].tolist()]
    for _ in range(resets):
        for _ in range(steps):
            out.append(env.step(np.zeros(env.num_envs, dtype=np.int64))[4]["episode_id"].tolist())
        out.append(env.reset()[1]["episode_id"].tolist())
    return out


def test_unseeded_envs_state_the_seed_they_use():
    a, b = make(seed=None), make(seed=None)
    assert a.np_random_seed == b.np_random_seed == a.split.seed  # the split's seed, not one Gymnasium invents
    assert _episodes(a) == _episodes(b) == _episodes(make(seed=a.split.seed))
    assert make(seed=4).np_random_seed == 4
    a.reset(seed=9)
    assert a.np_random_seed == 9


def test_assigning_np_random_replaces_the_generator_drawn_from():
    env = make(seed=0, step_limit=4)
    rng = np.random.default_rng(123)
    env.np_random = rng
    assert env.np_random is rng and env.np_random_seed == -1
    assert _episodes(env) == _episodes(make(seed=123, step_limit=4)) != _episodes(make(seed=0, step_limit=4))
    with pytest.raises(TypeError, match="np_random must be a numpy.random.Generator, got int 5"):
        env.np_random = 5


def test_numeric_infos_hold_the_same_numeric_keys_at_every_step():
    env = batched_env(fixture_split(), houses=2, robots=3, seed=0, mode="train", info="numeric")
    _, infos = env.reset(seed=0)
    reset_keys, keys, final_keys, ended = sorted(infos), None, None, 0
    for _ in range(30):
        _, _, _, _, infos = env.step(np.ones(6, dtype=np.int64))
        keys = keys or sorted(infos)
        assert sorted(infos) == keys and set(reset_keys) <= set(keys)  # a step adds the four final_* keys
        final = infos["final_info"]
        final_keys = final_keys or sorted(final)
        assert sorted(final) == final_keys
        arrays = [v for v in infos.values() if isinstance(v, np.ndarray)] + list(final.values())
        assert all(a.dtype != object and a.dtype.kind in "biuf" for a in arrays)
        mask = infos["_final_info"]
        ended += int(mask.sum())
        assert (final["outcome"][~mask] == -1).all() and set(final["outcome"][mask].tolist()) <= {0, 1, 2}
    assert ended > 0 and "direction_index" in keys and "robot_id" not in keys
    assert final_keys == ["bumps", "episode_id", "outcome", "return", "steps", "waypoints", "waypoints_reached"]
    text = env.direction_text(0)
    assert text == list(env.split.directions.values())[int(infos["direction_index"][0])].text
    with pytest.raises(ValueError, match="batched_env: info must be one of"):
        batched_env(fixture_split(), info="words")
