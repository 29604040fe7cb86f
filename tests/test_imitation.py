"""Imitation of the oracle: labels, bumps, the recurrent network and agent, the stream, the trainer."""

from __future__ import annotations

import csv
import dataclasses
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import fixture_split

from agents.imitate import Args, Batches, batch_tensors, bc_update, train
from agents.runs import ResumeRefused
from agents.imitation import (
    IL_AGENTS,
    ILConfig,
    RecurrentAgent,
    RecurrentFollowNet,
    bumped,
    is_il_checkpoint,
    load_il_checkpoint,
    save_il_checkpoint,
)
from agents.imitation_data import (
    Episodes,
    OracleLabels,
    StreamLeak,
    check_training_stream,
    collect,
    house_digest,
    training_stream,
)
from envs.world.paths import value_table
from envs.world.catalog import NUM_CLASSES, ROBOT
from envs.world.house import DELTAS
from envs.language import load_vocabulary
from envs.tasks.splits import load_split
from envs.world.views import view_table


def _model(attention: bool = True, seed: int = 0) -> RecurrentFollowNet:
    torch.manual_seed(seed)
    return RecurrentFollowNet(ILConfig(vocab_size=len(load_vocabulary()), num_classes=NUM_CLASSES, attention=attention))


# -- bumps ---------------------------------------------------------------------------------------
def test_bumped_is_true_exactly_for_a_forward_that_did_not_move():
    house = load_split("paper-train-v0").houses["paper-house1"]
    table = view_table(house)
    moves = walls = 0
    for r, c in zip(*np.nonzero(house.walkable)):
        for h in range(4):
            sem, dep = table.semantic[r, c, h][None], table.depth[r, c, h][None]
            if house.blocked[r, c, h]:  # the forward bumps: the view stays
                assert bumped(sem, dep, sem, dep, np.array([1]))[0]
                assert not bumped(sem, dep, sem, dep, np.array([0]))[0]  # a turn is never a bump
                walls += 1
                continue
            dr, dc = DELTAS[h]
            after = table.semantic[r + dr, c + dc, h][None], table.depth[r + dr, c + dc, h][None]
            assert not bumped(sem, dep, *after, np.array([1]))[0], (r, c, h)
            moves += 1
    assert moves > 1000 and walls > 250


def test_bumped_ignores_the_pixels_of_other_robots():
    house = load_split("paper-train-v0").houses["paper-house1"]
    table = view_table(house)
    sem, dep = table.semantic[5, 5, 1].copy(), table.depth[5, 5, 1].copy()
    moved_sem, moved_dep = sem.copy(), dep.copy()
    moved_sem[10:20, 10:20], moved_dep[10:20, 10:20] = ROBOT, 1.5  # a companion walked into view
    batch = np.stack([sem, sem]), np.stack([dep, dep]), np.stack([moved_sem, sem]), np.stack([moved_dep, dep + 0.5])
    assert bumped(*batch, np.array([1, 1])).tolist() == [True, False]


# -- oracle labels -------------------------------------------------------------------------------
def test_labels_are_the_oracles_actions_along_its_own_evaluated_paths(tmp_path):
    """Driving with the labels replays, episode by episode, the paths that the evaluator's oracle
    (OracleAgent with its privileged infos, giving way to companions) recorded."""
    from agents.oracle import OracleAgent
    from benchmark.evaluate import evaluate

    split = load_split("paper-novel-v0")
    report = evaluate(OracleAgent(), split, episodes=40, out=tmp_path / "oracle", progress=False)
    expected = {r["episode"]: r["path"] for r in report.records}
    from envs.faces.batched import batched_env

    env = batched_env(split, houses=min(32, len(split.rounds(2))), robots=2, seed=0, mode="eval")
    labeller = OracleLabels(env)
    obs, infos = env.reset(seed=0)
    paths = {}
    while not env.done:
        labels = labeller.labels(infos)
        assert ((labels >= 0) == infos["active"]).all()
        obs, _, _, _, infos = env.step(np.where(labels >= 0, labels, 0))
        for b in np.flatnonzero(infos["_final_info"]):
            paths[int(infos["final_info"]["episode_id"][b])] = infos["final_info"]["path"][b]
    assert expected and all(np.array_equal(paths[e], p) for e, p in expected.items())


def test_labels_of_a_robot_alone_are_optimal_from_states_off_the_oracles_path():
    """With random actions driving, every label is an action that brings the oracle's distance down."""
    split = load_split("gen-novel-v0")
    data = collect(split, robots=1, houses=16, seed=3, noise=0.6)
    assert len(data) == len(split.episodes) and data.frames > 2000
    # Replay the frames' poses through the value tables: a label is optimal where it lowers the distance.
    from envs.faces.batched import batched_env

    env = batched_env(split, houses=8, robots=1, seed=0, mode="eval")
    labeller = OracleLabels(env)
    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=0)
    checked = 0
    by_index = {e.index: e for e in split.episodes}
    while not env.done and checked < 3000:
        labels = labeller.labels(infos)
        for b in np.flatnonzero(infos["active"]):
            episode = by_index[int(infos["episode_id"][b])]
            table = value_table(split.house_of(episode), split.direction_of(episode).waypoints)
            pose = tuple(int(v) for v in env.engine.pose[b])
            k = int(env.engine.next_waypoint[b])
            now = table.distance(pose, k)
            after_pose, after_k = table.step(pose, k, int(labels[b]))
            assert table.distance(after_pose, after_k) == now - 1, (episode.index, pose, k)
            checked += 1
        actions = np.where(rng.random(env.num_envs) < 0.5, rng.integers(0, 3, env.num_envs), np.maximum(labels, 0))
        obs, _, _, _, infos = env.step(actions)
    assert checked >= 3000


def test_collect_records_every_episode_with_labels_bumps_and_previous_actions():
    split = fixture_split(step_limit=30)
    data = collect(split, houses=2, seed=0)
    assert len(data) == len(split.episodes) and sorted(data.episode_id.tolist()) == list(range(6))
    assert data.frames == int(data.length.sum()) and data.semantic.shape == (data.frames, 32, 32)
    assert data.depth.dtype == np.float16 and set(np.unique(data.label)) <= {0, 1, 2}
    firsts = data.prev[data.start]
    assert (firsts == -1).all() and (np.delete(data.prev, data.start) >= 0).all()
    assert not data.bump[data.start].any()
    assert (data.outcome == "full").all()  # the oracle finishes every episode of the fixture
    # Each episode's previous actions are its labels shifted by one (the oracle drove, no noise).
    for s, n in zip(data.start, data.length):
        assert (data.prev[s + 1:s + n] == data.label[s:s + n - 1]).all()
    # Each frame's stage is the waypoints reached before it: 0 at the start, one more after each
    # waypoint; the oracle reaches the last one by its last action, after the last frame.
    waypoints = {e.index: len(split.directions[e.direction].waypoints) for e in split.episodes}
    for s, n, eid in zip(data.start, data.length, data.episode_id):
        stage = data.stage[s:s + n].astype(int)
        assert stage[0] == 0 and (np.diff(stage) >= 0).all() and (np.diff(stage) <= 1).all()
        assert stage[-1] == waypoints[int(eid)] - 1, (stage, waypoints[int(eid)])
    assert data.stage.max() >= 1  # the fixture's directions have intermediate waypoints
    # With noise, some steps take another action than the label, and the next frame says which.
    noisy = collect(split, houses=2, seed=0, noise=0.5)
    inner = np.ones(noisy.frames, dtype=bool)
    inner[noisy.start] = False
    shifted = np.full(noisy.frames, -1)
    shifted[1:] = noisy.label[:-1]
    assert (noisy.prev[inner] != shifted[inner]).any() and (noisy.prev[inner] == shifted[inner]).any()


# -- the network and the agent -------------------------------------------------------------------
@pytest.mark.parametrize("attention", [True, False])
def test_the_agent_acts_as_the_training_pass_over_its_own_episodes_says(attention):
    """The agent drives (DAgger with beta 0, among companions): at every step of every recorded
    episode the action it took is the argmax of the training pass's logits over that episode, so
    acting (padding across robots, bumps read from the views, previous actions, the memory) and
    training compute the same policy."""
    from agents.follownet import CHECKPOINT_DIR
    from envs.tasks.episodes import fixed_rounds

    split = load_split("gen-novel-v0")
    split = fixed_rounds(split, split.rounds()[:12])
    name = "follownet-il-s0.pt" if attention else "no-attention-il-s0.pt"
    model = load_il_checkpoint(CHECKPOINT_DIR / name)[0]  # a trained policy: it moves, meets robots, bumps
    data = collect(split, houses=12, seed=0, learner=RecurrentAgent(model=model, deadlock_rule=False), beta=0.0)
    batch = batch_tensors(data, np.arange(len(data)))
    with torch.no_grad():
        views = model.encode_views(batch["semantic"], batch["depth"])
        padded = views.new_zeros(*batch["valid"].shape, views.shape[1])
        padded[batch["valid"]] = views
        logits = model.forward_sequences(padded, batch["tokens"], batch["prev"], batch["bump"])
    checked = 0
    for e, (s, n) in enumerate(zip(data.start, data.length)):
        taken = data.prev[s + 1:s + n]  # the action taken at step t is the next frame's previous action
        assert (logits[e, : n - 1].argmax(1).numpy() == taken).all(), e
        checked += n - 1
    assert checked > 500 and data.bump.any()  # steps after a bump are checked too


def test_the_agents_memory_starts_afresh_at_every_reset():
    split = fixture_split(step_limit=30)
    data = collect(split, houses=1, robots=1, seed=0)
    agent = RecurrentAgent(model=_model(True, seed=4))
    s, n = int(data.start[0]), int(data.length[0])
    frames = [{"semantic": data.semantic[s + t], "depth": data.depth[s + t].astype(np.float32),
               "instruction": data.tokens[0]} for t in range(n)]

    def play() -> list[int]:
        agent.reset({"h0/robot_0": {"direction": "..."}})
        return [agent.act({"h0/robot_0": f})["h0/robot_0"] for f in frames]

    first = play()
    assert agent._state["h0/robot_0"]["memory"].abs().sum() > 0
    assert play() == first  # the same episode again: the same actions, nothing carried over
    fresh = RecurrentAgent(model=agent.model)
    fresh.reset({"h0/robot_0": {}})
    assert [fresh.act({"h0/robot_0": f})["h0/robot_0"] for f in frames] == first


def test_deadlock_rule_turns_a_forward_after_two_bumps_into_the_better_turn():
    model = _model(True)
    with torch.no_grad():  # a policy that always says forward, then right over left
        model.policy[-1].weight.zero_()
        model.policy[-1].bias.copy_(torch.tensor([0.0, 5.0, 1.0]))
    split = load_split("paper-train-v0")
    table = view_table(split.houses["paper-house1"])
    r, c, h = next((r, c, h) for r, c in zip(*np.nonzero(split.houses["paper-house1"].walkable)) for h in range(4)
                   if split.houses["paper-house1"].blocked[r, c, h])
    wall = {"semantic": table.semantic[r, c, h], "depth": table.depth[r, c, h],
            "instruction": np.pad(np.array([5, 6, 7]), (0, 61))}
    # Steps 2 and 3 see bumps; at the second the forward becomes a turn. Counted since the last move
    # (the registered rule) the turn keeps the count, so with the wall still ahead it turns again; in a
    # row (the ablation) the turn starts the count again.
    for rule, since_move, expected in ((True, True, [1, 1, 2, 2, 2]), (True, False, [1, 1, 2, 1, 1]),
                                       (False, True, [1, 1, 1, 1, 1])):
        agent = RecurrentAgent(model=model, deadlock_rule=rule)
        agent.SINCE_MOVE = since_move
        agent.reset({"a": {}})
        got = []
        for _ in range(5):  # facing the wall (shown again after a turn too): each forward bumps
            got.append(agent.act({"a": wall})["a"])
        assert got == expected, (rule, since_move)
    assert RecurrentAgent(model=model, deadlock_rule=False).name == "follownet-il-norule"


def test_deadlock_rule_backs_off_from_a_robot_or_holds_by_the_episodes_draw():
    from agents.base import FORWARD, LEFT, RIGHT, episode_seed

    agent = RecurrentAgent(model=_model(True))
    logits = np.array([0.0, 5.0, 1.0])  # forward, then right over left

    def blocked(seed: int) -> tuple[int, dict]:
        agent.reset({"a": {"seed": episode_seed(0, seed)}})
        state = dict(agent._state["a"], bumps=2)
        return agent.rule(state, logits, FORWARD, robot_ahead=True, free_ahead=False), state

    choices = [blocked(seed) for seed in range(40)]
    backed = [state for action, state in choices if action == RIGHT]
    held = [state for action, state in choices if action == FORWARD]
    assert len(backed) + len(held) == 40 and 8 < len(backed) < 32  # a draw, about half and half
    assert all(state["retreat"] is not None for state in backed) and all(s["retreat"] is None for s in held)
    assert [a for a, _ in choices] == [blocked(seed)[0] for seed in range(40)]  # the episode's draws, again
    # Backing off: turn the same way while the next node is not free (at most three turns), then forward
    # for the drawn 1 to RETREAT nodes, then the network again.
    state = backed[0]
    steps = state["retreat"]["steps"]
    assert 1 <= steps <= RecurrentAgent.RETREAT
    assert agent.rule(state, logits, LEFT, free_ahead=False) == RIGHT
    assert [agent.rule(state, logits, LEFT, free_ahead=True) for _ in range(steps)] == [FORWARD] * steps
    assert state["retreat"] is None and agent.rule(state, logits, LEFT) == LEFT
    boxed = blocked(next(seed for seed, (a, _) in enumerate(choices) if a == RIGHT))[1]
    assert [agent.rule(boxed, logits, LEFT, free_ahead=False) for _ in range(3)] == [RIGHT, RIGHT, LEFT]
    # Into a wall (no robot in sight) the forward becomes the better turn, always, with nothing drawn.
    wall = dict(agent._state["a"], bumps=2)
    assert agent.rule(wall, logits, FORWARD, robot_ahead=False, free_ahead=False) == RIGHT and wall["retreat"] is None
    assert agent.rule(dict(wall, bumps=1), logits, FORWARD, robot_ahead=True) == FORWARD  # one bump: no rule


def test_counted_since_the_last_move_the_bumps_survive_turns_and_a_move_resets_them():
    from agents.base import FORWARD, RIGHT

    model = _model(True)
    with torch.no_grad():  # a policy that always says forward, then right over left
        model.policy[-1].weight.zero_()
        model.policy[-1].bias.copy_(torch.tensor([0.0, 5.0, 1.0]))
    house = load_split("paper-train-v0").houses["paper-house1"]
    table = view_table(house)
    poses = [(r, c, h) for r, c in zip(*np.nonzero(house.walkable)) for h in range(4)]
    wall_pose = next(p for p in poses if house.blocked[p])
    free_poses = [p for p in poses if RecurrentAgent.ahead(table.semantic[p][None], table.depth[p][None])[1][0]]
    words = np.pad(np.array([5, 6, 7]), (0, 61))

    def view(pose):
        return {"semantic": table.semantic[pose], "depth": table.depth[pose], "instruction": words}

    wall, free, other = view(wall_pose), view(free_poses[0]), view(free_poses[-1])
    # two bumps, the turn, the wall again after it, a free node, a move, then a wall: bumps 0 1 2 2 2 0 0 1
    frames = [wall, wall, wall, wall, free, other, wall, wall]
    for since_move, expected in ((False, [1, 1, 2, 1, 1, 1, 1, 1]), (True, [1, 1, 2, 2, 1, 1, 1, 1])):
        agent = RecurrentAgent(model=model)
        agent.SINCE_MOVE = since_move
        agent.reset({"a": {}})
        got, counts = [], []
        for frame in frames:
            got.append(agent.act({"a": frame})["a"])
            counts.append(agent._state["a"]["bumps"])
        assert got == expected, since_move
        assert counts == ([0, 1, 2, 0, 0, 0, 0, 1] if not since_move else [0, 1, 2, 2, 2, 0, 0, 1]), since_move
    # Bumped with the node ahead free (another robot claims it at the same step): a draw says who waits.
    agent = RecurrentAgent(model=model)
    agent.SINCE_MOVE = True
    logits = np.array([0.0, 5.0, 1.0])
    waits = 0
    for seed in range(40):
        agent.reset({"a": {"seed": seed}})
        contest = dict(agent._state["a"], bumps=2, bumped=True)
        action = agent.rule(contest, logits, FORWARD, robot_ahead=False, free_ahead=True)
        assert action in (FORWARD, RIGHT) and contest["retreat"] is None
        waits += action == RIGHT
    assert 8 < waits < 32
    turned = dict(agent._state["a"], bumps=2, bumped=False)  # turned to a free node since: it tries it
    assert agent.rule(turned, logits, FORWARD, robot_ahead=False, free_ahead=True) == FORWARD


def test_the_rules_view_of_what_is_ahead():
    from envs.world.catalog import ROBOT

    semantic = np.zeros((3, 32, 32), dtype=np.uint8)
    depth = np.full((3, 32, 32), 3.0, dtype=np.float32)
    semantic[1, 10:20, 15:17] = ROBOT  # a robot in sight straight ahead
    depth[2, 14:18, 14:18] = 0.5  # a wall half a metre ahead
    robot, free = RecurrentAgent.ahead(semantic, depth)
    assert robot.tolist() == [False, True, False] and free.tolist() == [True, False, False]


def test_checkpoints_load_with_weights_only(tmp_path):
    model = _model(False)
    save_il_checkpoint(tmp_path / "m.pt", model, list(load_vocabulary().tokens), {"frames": 3})
    assert is_il_checkpoint(tmp_path / "m.pt")
    torch.load(tmp_path / "m.pt", weights_only=True)
    loaded, data = load_il_checkpoint(tmp_path / "m.pt")
    assert not loaded.config.attention and data["metadata"] == {"frames": 3}
    for key, value in model.state_dict().items():
        assert torch.equal(value, loaded.state_dict()[key]), key
    from agents.follownet import FollowNet, save_checkpoint

    save_checkpoint(tmp_path / "dqn.pt", FollowNet(len(load_vocabulary()), NUM_CLASSES), list(load_vocabulary().tokens))
    assert not is_il_checkpoint(tmp_path / "dqn.pt")
    with pytest.raises(ValueError, match="not a recurrent FollowNet checkpoint"):
        load_il_checkpoint(tmp_path / "dqn.pt")


# -- the stream ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_stream():
    return training_stream(seed=5, new_houses=3, per_new_house=10, per_train_house=3, per_paper_house=0, family="gen")


def test_the_stream_holds_no_evaluation_house_text_or_route(small_stream):
    from envs.language import tokenize
    from envs.tasks.splits import list_splits

    unseen = {house_digest(h) for h in load_split("gen-unseen-v0").houses.values()}
    assert not unseen & {house_digest(h) for h in small_stream.houses.values()}
    train_texts = {d.text for d in load_split("gen-train-v0").directions.values()}
    for name in list_splits():
        split = load_split(name)
        if split.metadata.get("role") != "eval":
            continue
        texts = {" ".join(tokenize(d.text)) for d in split.directions.values()} - {
            " ".join(tokenize(t)) for t in train_texts}
        assert not texts & {" ".join(tokenize(d.text)) for d in small_stream.directions.values()}, name
    new = [h for h in small_stream.houses if h.startswith("il-house-")]
    assert len(new) == 3 and len(small_stream.episodes) > 1185  # gen-train-v0's own episodes and more
    check_training_stream(small_stream)  # the check it was built with passes on it


def test_the_stream_check_refuses_an_evaluation_direction_or_house(small_stream):
    novel = load_split("gen-novel-v0")
    leaked = next(iter(novel.directions.values()))
    doctored = dataclasses.replace(small_stream, directions={**small_stream.directions, leaked.id: leaked})
    with pytest.raises(StreamLeak, match=f"direction {leaked.id!r} has the text of an evaluation direction"):
        check_training_stream(doctored)
    reworded = tuple(dataclasses.replace(s, text="go on.") for s in leaked.steps)
    route = dataclasses.replace(leaked, id="copy", steps=reworded)
    doctored = dataclasses.replace(small_stream, directions={**small_stream.directions, "copy": route})
    with pytest.raises(StreamLeak, match="the route"):
        check_training_stream(doctored)
    unseen = next(iter(load_split("gen-unseen-v0").houses.values()))
    renamed = dataclasses.replace(unseen, name="innocent-name") if dataclasses.is_dataclass(unseen) else unseen
    doctored = dataclasses.replace(small_stream, houses={**small_stream.houses, "innocent-name": renamed})
    with pytest.raises(StreamLeak, match="is an evaluation split's house"):
        check_training_stream(doctored)


def test_the_stream_is_the_same_for_the_same_seed(small_stream):
    again = training_stream(seed=5, new_houses=3, per_new_house=10, per_train_house=3, per_paper_house=0, family="gen")
    assert again.episodes == small_stream.episodes and list(again.directions) == list(small_stream.directions)
    assert [d.text for d in again.directions.values()] == [d.text for d in small_stream.directions.values()]


# -- the trainer ---------------------------------------------------------------------------------
def _args(tmp_path: Path, **changes) -> Args:
    base = dict(agent="follownet-il", seed=1, frames=1200, batch_episodes=3, checkpoint_every=400, log_every=300,
                eval_every=0, passes=2, noise=0.3, progress=False, tensorboard=False, out=str(tmp_path))
    base.update(changes)
    return Args(**base)


def _rows(path: Path) -> list[tuple]:
    with open(path, newline="") as fh:
        rows = csv.DictReader(fh)
        return [(r["env_step"], r["updates"], r["key"], r["value"]) for r in rows if r["key"] != "charts/SPS"]


@pytest.mark.parametrize("anneal_lr", [False, True])
def test_a_resumed_run_continues_bit_for_bit(tmp_path, anneal_lr):
    splits = [fixture_split(step_limit=30)]
    straight = train(_args(tmp_path / "a", anneal_lr=anneal_lr), splits=splits)
    train(_args(tmp_path / "b", anneal_lr=anneal_lr), stop_at=500, splits=splits)
    stopped = load_il_checkpoint(tmp_path / "b" / "model.pt")[1]["metadata"]["frames"]
    assert 500 <= stopped < straight["frames"]
    resumed = train(_args(tmp_path / "b", anneal_lr=anneal_lr), splits=splits)
    assert resumed["frames"] == straight["frames"] and resumed["updates"] == straight["updates"]
    a, b = (load_il_checkpoint(tmp_path / d / "model.pt")[0].state_dict() for d in "ab")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert _rows(tmp_path / "a" / "metrics.csv") == _rows(tmp_path / "b" / "metrics.csv")
    assert any(k == "losses/bc_loss" for _, _, k, _ in _rows(tmp_path / "a" / "metrics.csv"))


def test_anneal_lr_lowers_the_learning_rate_linearly_to_zero(tmp_path):
    from agents.imitate import learning_rate

    args = _args(tmp_path, anneal_lr=True, learning_rate=1e-3)
    assert learning_rate(args, 0) == 1e-3 and learning_rate(args, 600) == pytest.approx(5e-4)
    assert learning_rate(args, 1200) == 0.0 and learning_rate(args, 5000) == 0.0
    assert learning_rate(_args(tmp_path), 600) == 1e-3  # off by default: the shipped recipe's constant rate
    train(args, splits=[fixture_split(step_limit=30)])
    logged = [(int(f), float(v)) for f, _, k, v in _rows(tmp_path / "metrics.csv") if k == "charts/learning_rate"]
    assert len(logged) >= 3
    # each row's rate is that of the window's last update, made after fewer frames than the row's
    assert all(1e-3 * (1 - f / 1200) < v < 1e-3 for f, v in logged)
    assert [v for _, v in logged] == sorted((v for _, v in logged), reverse=True)


def test_a_resume_with_other_options_is_refused(tmp_path):
    from agents.imitate import ResumeRefused, main

    splits = [fixture_split(step_limit=30)]
    train(_args(tmp_path, frames=200), splits=splits)
    with pytest.raises(ResumeRefused, match="--learning-rate"):
        train(_args(tmp_path, learning_rate=0.5), splits=splits)
    # more frames continue a constant-rate run; an annealed one follows --frames, so it is refused there
    train(_args(tmp_path / "anneal", frames=200, anneal_lr=True), splits=splits)
    with pytest.raises(ResumeRefused, match="--frames 200, not 400"):
        train(_args(tmp_path / "anneal", frames=400, anneal_lr=True), splits=splits)
    assert main(["--out", str(tmp_path), "--seed", "1", "--noise", "0.2"]) == 2


def test_batches_draw_every_episode_and_sort_by_length():
    lengths = np.arange(1, 201)
    batches, rng = Batches(lengths, 10), np.random.default_rng(0)
    drawn = [batches.next(rng) for _ in range(20)]
    assert sorted(np.concatenate(drawn).tolist()) == list(range(200))  # one epoch: each episode once
    assert all(np.ptp(lengths[b]) < 60 for b in drawn)  # length-sorted pools: batches of like lengths


@pytest.mark.slow
def test_behaviour_cloning_on_one_step_directions_reaches_near_oracle_success(tmp_path):
    from benchmark.evaluate import evaluate
    from envs.world.generate import generate_house
    from envs.language.grounded import generate_directions
    from envs.tasks.splits import build_split

    rng = np.random.default_rng(3)
    house = generate_house(rng, size="apartment", name="bc-fixture")
    vocab = load_vocabulary()
    directions = [d for d in generate_directions(house, rng, 16, steps=(1, 1)) if not vocab.unknown_tokens(d.text)]
    split = build_split("bc-fixture-v0", [house], directions[:10], episodes=80, seed=1, robots=2)
    args = _args(tmp_path, frames=120_000, batch_episodes=16, checkpoint_every=200_000, log_every=5_000, passes=3,
                 noise=0.2)
    train(args, splits=[split])
    from agents.oracle import OracleAgent

    oracle = evaluate(OracleAgent(), split, out=tmp_path / "oracle", progress=False).summary["full_success"]
    learnt = evaluate(RecurrentAgent(tmp_path / "model.pt"), split, out=tmp_path / "il",
                      progress=False).summary["full_success"]
    assert oracle >= 0.95 and learnt >= 0.85 * oracle, (learnt, oracle)


def test_bc_update_lowers_the_loss_on_a_fixed_batch():
    split = fixture_split(step_limit=30)
    data = collect(split, houses=2, seed=0)
    model = _model(True)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    batch = batch_tensors(data, np.arange(len(data)))
    losses = [bc_update(model, optimizer, batch, 1.0)[0] for _ in range(40)]
    assert losses[-1] < 0.5 * losses[0]


@pytest.mark.parametrize("release", [False, True])
def test_concatenate_is_numpys_concatenate_and_release_empties_the_parts(release):
    split = fixture_split(step_limit=30)
    one, two = collect(split, houses=2, seed=0), collect(split, houses=2, seed=1, noise=0.5)
    expected = {k: np.concatenate([getattr(one, k), getattr(two, k)]) for k in Episodes.__dataclass_fields__}
    expected["start"] = np.concatenate([one.start, two.start + one.frames])
    frames = one.frames + two.frames
    joined = Episodes.concatenate([one, two], release=release)
    for name, want in expected.items():
        got = getattr(joined, name)
        assert got.dtype == want.dtype and np.array_equal(got, want), name
    assert joined.frames == frames and len(joined) == len(expected["start"])
    assert joined.start[-1] + joined.length[-1] == frames
    for part in (one, two):  # released: no episodes left, every field still of its dtype and row shape
        assert (len(part), part.frames) == ((0, 0) if release else (len(part), part.frames))
        if release:
            assert part.semantic.shape[1:] == joined.semantic.shape[1:] and part.outcome.dtype.kind == "U"
    with pytest.raises(ValueError, match="no episodes"):
        Episodes.concatenate([one, two] if release else [])


def test_frames_store_joins_rows_across_blocks_in_order(monkeypatch):
    from agents.imitation_data import _Frames

    monkeypatch.setattr(_Frames, "BLOCK", 7)
    store, rows = _Frames((2, 3), np.float16), []
    rng = np.random.default_rng(0)
    for n in (3, 7, 1, 0, 15, 4, 7):  # within a block, exactly one, spanning several, empty
        part = rng.normal(size=(n, 2, 3)).astype(np.float16)
        store.extend(part)
        rows.append(part)
    joined = store.join()
    assert joined.dtype == np.float16 and np.array_equal(joined, np.concatenate(rows))
    assert store.join().shape == (0, 2, 3)  # the store is left empty


def test_the_stage_loss_trains_a_head_on_the_memory_and_leaves_the_policy_as_it_was(tmp_path):
    from agents.imitate import STAGES, _load_data, _save_data

    split = fixture_split(step_limit=30)
    data = collect(split, houses=2, seed=0)
    batch = batch_tensors(data, np.arange(len(data)))
    assert (batch["stage"][batch["valid"]] >= 0).all() and (batch["stage"][~batch["valid"]] == -1).all()
    torch.manual_seed(0)
    model = RecurrentFollowNet(ILConfig(vocab_size=len(load_vocabulary()), num_classes=NUM_CLASSES, stages=STAGES))
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    _, _, off = bc_update(model, optimizer, batch, 1.0)  # weight 0: the head is not trained
    assert off == 0.0 and model.stage_head.weight.grad is None
    stage_losses = [bc_update(model, optimizer, batch, 1.0, stage_loss=1.0)[2] for _ in range(30)]
    assert model.stage_head.weight.grad is not None and stage_losses[-1] < 0.5 * stage_losses[0]
    # a model without the head (the registered ones) has no such parameters, whatever the weight
    assert _model(True).stage_head is None and bc_update(_model(True), optimizer, batch, 1.0, stage_loss=1.0)[2] == 0.0
    # data cached before the stage was kept reads back with the stage unknown (-1), which the loss leaves out
    _save_data(tmp_path / "d.npz", data)
    old = dict(np.load(tmp_path / "d.npz"))
    del old["stage"]
    np.savez(tmp_path / "old.npz", **old)
    unknown = _load_data(tmp_path / "old.npz")
    assert (unknown.stage == -1).all() and (unknown.label == data.label).all()
    assert bc_update(model, optimizer, batch_tensors(unknown, np.arange(len(unknown))), 1.0, stage_loss=1.0)[2] == 0.0


def test_a_run_with_the_stage_loss_logs_it_and_its_checkpoint_plays(tmp_path):
    from agents.imitate import data_path

    splits = [fixture_split(step_limit=30)]
    assert data_path(_args(tmp_path, stage_loss=0.5), splits) != data_path(_args(tmp_path), splits)
    train(_args(tmp_path, stage_loss=0.5), splits=splits)
    rows = _rows(tmp_path / "metrics.csv")
    assert any(k == "losses/stage_loss" and float(v) > 0 for _, _, k, v in rows)
    agent = RecurrentAgent(tmp_path / "model.pt")
    assert agent.model.config.stages > 0
    from benchmark.evaluate import evaluate

    report = evaluate(agent, splits[0], out=tmp_path / "eval", progress=False)
    assert report.summary["episodes"] == len(splits[0].episodes)


def test_the_networks_sizes_are_options_and_travel_in_the_checkpoint(tmp_path):
    from agents.imitate import model_config

    assert (model_config(_args(tmp_path)).d_s, model_config(_args(tmp_path)).policy_hidden) == (32, 64)
    assert (model_config(_args(tmp_path)).class_channels, model_config(_args(tmp_path)).conv_channels) == (3, (8, 16))
    args = _args(tmp_path, view_features=40, policy_hidden=96, class_channels=5, tower_width=2, frames=300)
    config = model_config(args)
    assert (config.d_s, config.d_d, config.policy_hidden) == (40, 40, 96)
    assert (config.class_channels, config.conv_channels) == (5, (16, 32))
    train(args, splits=[fixture_split(step_limit=30)])
    agent = RecurrentAgent(tmp_path / "model.pt")
    assert agent.model.config == config and agent.model.policy[0].out_features == 96
    assert (agent.model.towers.sem_conv1.out_channels, agent.model.towers.depth_conv2.out_channels) == (5, 32)
    old = config.to_dict()
    del old["class_channels"], old["conv_channels"]  # a checkpoint older than the fields: FollowNet's
    assert ILConfig.from_dict(old) == dataclasses.replace(config, class_channels=3, conv_channels=(8, 16))
    with pytest.raises(ValueError, match="--view-features"):
        Args(view_features=0)
    with pytest.raises(ValueError, match="--tower-width"):
        Args(tower_width=0)


def test_bench_imitate_prints_the_labelling_and_update_rates(capsys):
    from benchmark.bench_imitate import main

    assert main(["--episodes", "30", "--updates", "2", "--no-stream"]) == 0
    out = capsys.readouterr().out
    assert "labelled robot-steps/s" in out and "frames/s" in out and "projected" not in out


@pytest.mark.slow
def test_bench_imitate_prints_the_sharded_collections_rates(capsys):
    from benchmark.bench_imitate import main

    assert main(["--episodes", "30", "--updates", "2", "--no-stream", "--workers", "2", "--shard-episodes", "90"]) == 0
    out = capsys.readouterr().out
    assert "2 shards in local processes, start-up included" in out and "the rollouts alone" in out


def test_the_trainers_held_out_play_gives_the_evaluators_outcomes(tmp_path):
    """agents.imitate.play (no benchmark import) and benchmark.evaluate agree episode by episode."""
    from agents.follownet import CHECKPOINT_DIR
    from agents.imitate import play
    from benchmark.evaluate import evaluate
    from envs.tasks.episodes import fixed_rounds

    split = load_split("gen-steps2-v0")
    model = load_il_checkpoint(CHECKPOINT_DIR / "follownet-il-s0.pt")[0]  # the shipped one: it succeeds and fails
    rounds = split.rounds()[:8]
    outcomes = play(RecurrentAgent(model=model), fixed_rounds(split, rounds))
    report = evaluate(RecurrentAgent(model=model), split, episodes=len(split.episodes), out=tmp_path, progress=False)
    by_index = {r["episode"]: r["outcome"] for r in report.records}
    assert outcomes == [by_index[e.index] for r in rounds for e in r]
    assert len(set(outcomes)) > 1


def test_the_wide_phrasing_stream_says_what_the_v1_stream_cannot():
    from benchmark.phrasing import in_reach

    wide = training_stream(seed=5, new_houses=2, per_new_house=15, per_train_house=0, per_paper_house=0,
                           family="gen", phrasing="wide")
    texts = [s.text for d in wide.directions.values() if d.id.startswith("il/il-house") for s in d.steps]
    assert texts and all(in_reach(t, "wide") for t in texts)
    assert any(not in_reach(t) for t in texts)  # some step only the wide lexicon can say
    with pytest.raises(ValueError, match="phrasing must be one of"):
        training_stream(seed=5, new_houses=1, family="gen", phrasing="poetic")


def test_sharded_collection_records_each_episode_as_one_process_does():
    """Two workers (local processes) play every other round each: every episode's views, labels (the
    oracle's actions), previous actions and bumps are the ones one process records."""
    from agents.imitation_data import collect_sharded

    split = fixture_split(step_limit=30)
    one, two = collect(split, seed=4), collect_sharded(split, 2, seed=4)

    def by_episode(data):
        return {int(data.episode_id[i]): tuple(getattr(data, key)[s:s + n].tobytes()
                                                for key in ("semantic", "depth", "label", "prev", "bump"))
                for i, (s, n) in enumerate(zip(data.start, data.length))}

    assert by_episode(one) == by_episode(two) and len(two) == len(split.episodes)
    assert by_episode(collect_sharded(split, 2, seed=4)) == by_episode(two)  # reproducible for a count
    assert pickle.loads(pickle.dumps(split)).rounds() == split.rounds()  # a split crosses to a worker


def test_the_trainer_with_workers_collects_and_runs_dagger_in_worker_processes(tmp_path):
    splits = [fixture_split(step_limit=30)]
    result = train(_args(tmp_path / "w", workers=2, dagger_rounds=1, frames=800), splits=splits)
    assert result["frames"] >= 800 and (tmp_path / "w" / "data-dagger0.npz").exists()
    with pytest.raises(ValueError, match="--ray needs --workers N"):
        _args(tmp_path, ray="auto")
    with pytest.raises(ResumeRefused, match="--workers"):  # the data depend on the shards
        train(_args(tmp_path / "w", workers=3, dagger_rounds=1, frames=800), splits=splits)


# -- mirrored episodes (--mirror) ------------------------------------------------------------------
def _mirror_house(house):
    """The house seen in a mirror: column c becomes C - 1 - c (x becomes C - x)."""
    from envs.world.house import House

    d = house.to_dict()
    C = house.grid_shape[1]
    assert not d["walls"]  # the generated houses below have none (their format need not be mirrored here)
    d["name"] += "-mirror"
    d["room_map"] = [row[::-1] for row in d["room_map"]]
    d["doors"] = [{**door, "cells": [[r, C - 1 - c] for r, c in door["cells"]]} for door in d["doors"]]
    d["furniture"] = [{**f, "footprint": [C - f["footprint"][2], f["footprint"][1], C - f["footprint"][0],
                                          f["footprint"][3]]} for f in d["furniture"]]
    return House.from_dict(d)


def test_a_flipped_view_is_the_view_in_the_mirrored_house():
    """What --mirror relies on: the camera's pixel columns are symmetric, so the view from (r, c, h)
    flipped left to right is the view from (r, C - 1 - c, -h) in the mirrored house (up to the
    raycaster's ties on a few edge pixels)."""
    from envs.world.generate import generate_house

    house = generate_house(np.random.default_rng(3), rows=10, cols=12, name="mirror-test")
    mirrored = _mirror_house(house)
    a, b = view_table(house), view_table(mirrored)
    R, C = house.grid_shape
    r, c = np.nonzero(house.walkable)
    for h in range(4):
        flipped_s, flipped_d = a.semantic[r, c, h][:, :, ::-1], a.depth[r, c, h][:, :, ::-1]
        seen_s, seen_d = b.semantic[r, C - 1 - c, (-h) % 4], b.depth[r, C - 1 - c, (-h) % 4]
        assert (flipped_s == seen_s).mean() > 0.9999
        assert (np.abs(flipped_d - seen_d) < 1e-4).mean() > 0.9999


def test_batch_tensors_mirrors_the_chosen_episodes_only():
    split = fixture_split(step_limit=30)
    data = collect(split, houses=2, seed=0, noise=0.3)
    vocabulary = list(load_vocabulary().tokens)
    swap = (vocabulary.index("left"), vocabulary.index("right"))
    episodes = np.arange(len(data))
    mirrored = np.zeros(len(data), dtype=bool)
    mirrored[::2] = True
    data.tokens[0, :2] = swap  # make sure a mirrored direction holds both words
    plain = batch_tensors(data, episodes)
    seen = batch_tensors(data, episodes, mirrored, swap)
    rows = np.broadcast_to(mirrored[:, None], plain["valid"].shape)[plain["valid"].numpy()]
    assert torch.equal(seen["semantic"][~rows], plain["semantic"][~rows])
    assert torch.equal(seen["semantic"][rows], plain["semantic"][rows].flip(-1))
    assert torch.equal(seen["depth"][rows], plain["depth"][rows].flip(-1))
    swapped = torch.tensor([2, 1, 0])
    assert torch.equal(seen["label"][~mirrored], plain["label"][~mirrored])
    valid = plain["valid"][mirrored]
    assert torch.equal(seen["label"][mirrored][valid], swapped[plain["label"][mirrored][valid]])
    prev = torch.tensor([0, 3, 2, 1])  # 0: none, 1 + action
    assert torch.equal(seen["prev"][mirrored], prev[plain["prev"][mirrored]])
    assert seen["tokens"][0, :2].tolist() == [swap[1], swap[0]] and torch.equal(seen["tokens"][1], plain["tokens"][1])
    assert (plain["label"][mirrored][valid] != 1).any()  # turns were there to swap
    assert torch.equal(seen["bump"], plain["bump"]) and torch.equal(seen["valid"], plain["valid"])
    with pytest.raises(ValueError, match="swap_tokens"):
        batch_tensors(data, episodes, mirrored)


def test_mirror_is_checked_and_changes_what_is_learnt(tmp_path):
    with pytest.raises(ValueError, match="--mirror must be in"):
        _args(tmp_path, mirror=1.5)
    splits = [fixture_split(step_limit=30)]
    a = train(_args(tmp_path / "a", frames=400), splits=splits)
    b = train(_args(tmp_path / "b", frames=400, mirror=0.5), splits=splits)
    assert a["frames"] > 0 and b["frames"] > 0
    wa, wb = (load_il_checkpoint(tmp_path / d / "model.pt")[0].state_dict() for d in "ab")
    assert any(not torch.equal(wa[k], wb[k]) for k in wa)  # mirrored batches changed what was learnt


# -- several seeds (--seeds) -----------------------------------------------------------------------
def test_seeds_give_one_run_each_and_refuse_what_does_not_go_together(tmp_path):
    from agents.imitate import main, parse_runs

    runs, jobs, ray = parse_runs(["--seeds", "2", "0", "--jobs", "2", "--frames", "500"])
    assert [r.seed for r in runs] == [2, 0] and [r.out for r in runs] == ["runs/follownet-il-s2", "runs/follownet-il-s0"]
    assert jobs == 2 and ray == "" and all(r.frames == 500 and not r.progress for r in runs)
    runs, _, ray = parse_runs(["--seeds", "1", "--out", str(tmp_path / "il-{seed}"), "--ray", "auto"])
    assert runs[0].out == str(tmp_path / "il-1") and ray == "auto" and runs[0].ray == ""  # no --workers: placement only
    runs, _, _ = parse_runs(["--seeds", "1", "--ray", "auto", "--workers", "2"])
    assert runs[0].ray == "auto"  # with --workers the collection shards are Ray tasks too
    assert Path(runs[0].out).is_absolute()  # a Ray task runs in its node's own working directory
    runs, _, _ = parse_runs(["--seeds", "1", "7", "--out", "runs/il-{seed:02d}", "--data-dir", "data/{seed}"])
    assert [(r.out, r.data_dir) for r in runs] == [("runs/il-01", "data/1"), ("runs/il-07", "data/7")]
    for argv, message in [(["--seeds", "1", "1"], "--seeds repeat"), (["--seed", "3", "--seeds", "1"], "not both"),
                          (["--seeds", "1", "2", "--out", "runs/x"], "put {seed} in it"),
                          (["--jobs", "2"], "--jobs needs --seeds"), (["--seeds", "1", "--jobs", "0"], "positive"),
                          (["--seeds", "1", "--jobs", "2", "--ray", "auto"], "--jobs or --ray"),
                          (["--seeds", "1", "--out", "runs/{agent}-{seed}"], "only {seed} may be filled in"),
                          (["--seeds", "1", "--data-dir", "d/{seed"], "only {seed} may be filled in")]:
        with pytest.raises(ValueError, match=message):
            parse_runs(argv)
        assert main(argv) == 2


def test_runs_of_several_seeds_in_processes_are_what_each_makes_alone(tmp_path):
    from agents.imitate import train_runs

    splits = [fixture_split(step_limit=30)]
    alone = [train(_args(tmp_path / f"alone-{seed}", seed=seed, frames=300), splits=splits) for seed in (1, 2)]
    runs = [_args(tmp_path / f"grid-{seed}", seed=seed, frames=300) for seed in (1, 2)]
    results = train_runs(runs, jobs=2, splits=splits)
    assert [r["frames"] for r in results] == [a["frames"] for a in alone] and [r["seed"] for r in results] == [1, 2]
    for seed in (1, 2):
        a, b = (load_il_checkpoint(tmp_path / f"{kind}-{seed}" / "model.pt")[0].state_dict() for kind in ("alone", "grid"))
        assert all(torch.equal(a[k], b[k]) for k in a)
        assert _rows(tmp_path / f"alone-{seed}" / "metrics.csv") == _rows(tmp_path / f"grid-{seed}" / "metrics.csv")


def test_gen_robots_crowds_the_generated_houses_of_the_stream_and_names_its_own_data(tmp_path):
    from agents.imitate import data_path, streams

    small = dict(new_houses=1, per_new_house=4, per_train_house=0, per_paper_house=1, paper_repeats=1)
    gen, paper = streams(_args(tmp_path, **small))
    assert (gen.robots, paper.robots) == (3, 2)  # the evaluation splits' defaults
    crowded = streams(_args(tmp_path, gen_robots=4, **small))
    assert (crowded[0].robots, crowded[1].robots) == (4, 2)
    assert crowded[0].episodes == gen.episodes  # the same episodes, played four to a house
    assert data_path(_args(tmp_path, gen_robots=4, **small), crowded) != data_path(_args(tmp_path, **small), [gen, paper])
    with pytest.raises(ValueError, match="--gen-robots must be positive"):
        Args(gen_robots=0)


def test_joining_the_frames_holds_about_one_copy_of_them():
    # In a fresh process (ru_maxrss is a process's peak): 256 MB of frames recorded as many episodes,
    # as collect records them, then joined. Many small per-episode arrays joined by np.concatenate
    # peak at two copies (their memory stays in the allocator's heap); the blocks give theirs back.
    import subprocess
    import sys

    code = """
import resource, numpy as np
from agents.imitation_data import _Frames
rss = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
rng, store, size = np.random.default_rng(0), _Frames((32, 32), np.float16), 0
while size < 256 * 2 ** 20:
    rows = np.full((int(rng.integers(5, 40)), 32, 32), 1.0, dtype=np.float16)
    store.extend(rows)
    size += rows.nbytes
before = rss()
joined = store.join()
assert joined.nbytes == size and float(joined.min()) == 1.0
print((rss() - before) / size)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert float(out.stdout) < 0.35, out.stdout


def test_every_shipped_checkpoint_is_a_finished_run_of_the_trainers_defaults():
    """agents/checkpoints/<agent>-s<seed>.pt of the il family: each loads with weights_only, was
    trained by ``python -m agents.imitate --agent AGENT --seed SEED`` (the defaults are the recipe),
    to its frames, and its log results/training/<agent>-s<seed>.csv ends where it did."""
    import re

    from agents.follownet import CHECKPOINT_DIR
    from agents.imitate import parse_args

    root = Path(__file__).resolve().parents[1]
    checkpoints = sorted(p for agent in IL_AGENTS for p in Path(CHECKPOINT_DIR).glob(f"{agent}-s*.pt"))
    assert [p.stem for p in checkpoints] == [f"{a}-s{s}" for a in sorted(IL_AGENTS) for s in range(3)]
    for path in checkpoints:
        agent, seed = re.fullmatch(r"(.+)-s(\d+)", path.stem).groups()
        assert is_il_checkpoint(path), path.name
        model, data = load_il_checkpoint(path)
        meta = data["metadata"]
        wanted = dataclasses.asdict(parse_args(["--agent", agent, "--seed", seed]))
        assert meta["args"] == {k: wanted[k] for k in meta["args"]}, path.name
        assert (meta["agent"], meta["seed"]) == (agent, int(seed)) and meta["frames"] >= wanted["frames"]
        assert model.config.attention == (agent == "follownet-il")
        with open(root / "results" / "training" / f"{path.stem}.csv") as f:
            rows = list(csv.reader(f))
        assert rows[0][0] == "env_step" and int(rows[-1][0]) == meta["frames"], path.name
