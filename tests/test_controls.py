"""Language controls (benchmark.controls): what the agent is shown, what is scored, what is logged."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.base import episode_seed
from agents.registry import AgentSpecError, load_agent
from benchmark.controls import ShownDirections
from benchmark.controls_cli import run_controls
from benchmark.evaluate import evaluate
from benchmark.records import RecordError, read_records, validate_record
from envs.language import load_vocabulary
from envs.tasks.splits import load_split

ROOT = Path(__file__).resolve().parent.parent


class Recorder:
    """Turn-at-wall's policy (reads no words) that remembers what it was shown per episode."""

    name = "recorder"

    def __init__(self) -> None:
        self.texts: dict[int, str] = {}
        self.tokens: dict[int, set[bytes]] = {}
        self.episode: dict[str, int] = {}
        # The test knows what an agent does not: which episode each opaque seed (evaluation seed 0) is.
        self.of_seed = {episode_seed(0, e.index): e.index for e in load_split("paper-novel-v0").episodes}

    def reset(self, infos):
        for rid, info in infos.items():
            self.episode[rid] = self.of_seed[info["seed"]]
            self.texts[self.episode[rid]] = info["direction"]

    def act(self, observations):
        out = {}
        for rid, obs in observations.items():
            self.tokens.setdefault(self.episode[rid], set()).add(np.asarray(obs["instruction"]).tobytes())
            out[rid] = 2 if obs["depth"][:, 14:18].min() < 0.9 else 1
        return out


@pytest.fixture(scope="module")
def novel():
    return load_split("paper-novel-v0")


def shown(split, language, seed=0):
    vocabulary = load_vocabulary()
    return ShownDirections(split, language, seed, vocabulary, 64)


def test_swap_shows_another_direction_of_the_same_house_with_its_goal_elsewhere(novel):
    a, b = shown(novel, "swap"), shown(novel, "swap")
    by_text = {d.text: d for d in novel.directions.values()}
    picked = set()
    for episode in novel.episodes:
        true = novel.direction_of(episode)
        other = by_text[a.text(episode)]
        assert other.house == true.house and not (other.goal & true.goal), episode.index
        assert np.array_equal(a.tokens(episode), load_vocabulary().encode(other.text, 64))
        assert a.text(episode) == b.text(episode)  # a pure function of (split, control, seed, episode)
        picked.add(other.id)
    assert len(picked) > 5  # drawn per episode, not one substitute for all
    reseeded = shown(novel, "swap", seed=1)
    assert any(reseeded.text(e) != a.text(e) for e in novel.episodes)


def test_shuffle_keeps_the_words_and_loses_their_order(novel):
    s, vocabulary = shown(novel, "shuffle"), load_vocabulary()
    moved = 0
    for episode in novel.episodes:
        given = vocabulary.encode(novel.direction_of(episode).text, 64)
        tokens = s.tokens(episode)
        real = int(np.count_nonzero(given))
        assert sorted(tokens[:real]) == sorted(given[:real]) and not tokens[real:].any(), episode.index
        assert np.array_equal(vocabulary.encode(s.text(episode), 64), tokens)  # the text says what the tokens say
        moved += not np.array_equal(tokens, given)
    assert moved == len(novel.episodes)


def test_unknown_control_is_refused(novel):
    with pytest.raises(ValueError, match="unknown language control 'blank'.*given, swap, shuffle"):
        evaluate(Recorder(), novel, language="blank", progress=False)


@pytest.mark.parametrize("language", ["swap", "shuffle"])
def test_agent_is_shown_the_control_and_scored_on_its_own_direction(novel, tmp_path, language):
    given_agent, agent = Recorder(), Recorder()
    given = evaluate(given_agent, novel, out=tmp_path / "given", progress=False)
    report = evaluate(agent, novel, out=tmp_path / language, progress=False, language=language)
    control = shown(novel, language)
    for episode in novel.episodes:
        assert agent.texts[episode.index] == control.text(episode)
        assert not np.array_equal(control.tokens(episode), load_vocabulary().encode(novel.direction_of(episode).text, 64))
        assert agent.tokens[episode.index] == {control.tokens(episode).tobytes()}
    # This agent reads no words, so its episodes are the same; the records add what it was shown.
    for g, r in zip(given.records, report.records, strict=True):
        assert r.pop("language") == language and r.pop("shown") == control.text(novel.episodes[g["episode"]])
        assert r == g
    assert report.summary["language"] == language and given.summary["language"] == "given"
    assert [validate_record(r) for r in read_records(tmp_path / language / "episodes.jsonl")]


def test_the_oracle_still_solves_every_swapped_episode(novel, tmp_path):
    # The privileged oracle plans on the true waypoints: swapping the words changes nothing it
    # sees, so a full score proves that the episode is scored on its own direction.
    report = evaluate(load_agent("oracle"), novel, out=tmp_path, progress=False, language="swap")
    assert report.summary["full_success"] == 1.0


def test_resume_refuses_a_log_of_another_control(novel, tmp_path):
    evaluate(Recorder(), novel, out=tmp_path, progress=False, language="swap", episodes=10)
    with pytest.raises(RecordError, match="language is 'swap', this run's is 'given'"):
        evaluate(Recorder(), novel, out=tmp_path, progress=False, resume=True)
    with pytest.raises(RecordError, match="language is 'swap', this run's is 'shuffle'"):
        evaluate(Recorder(), novel, out=tmp_path, progress=False, resume=True, language="shuffle")
    evaluate(Recorder(), novel, out=tmp_path / "plain", progress=False, episodes=10)
    with pytest.raises(RecordError, match="language is 'given', this run's is 'swap'"):
        evaluate(Recorder(), novel, out=tmp_path / "plain", progress=False, resume=True, language="swap")
    again = evaluate(Recorder(), novel, out=tmp_path, progress=False, resume=True, language="swap")
    assert again.summary["episodes"] == len(novel.episodes)


def test_record_validation_of_the_control_fields(novel, tmp_path):
    record = evaluate(Recorder(), novel, out=tmp_path, progress=False, language="swap", episodes=1).records[0]
    for language in ("blank", "given"):  # a record played with its own direction has no language field
        with pytest.raises(RecordError, match="'language' should be one of swap, shuffle"):
            validate_record(dict(record, language=language))
    del record["shown"]
    with pytest.raises(RecordError, match="needs 'shown'"):
        validate_record(record)


def test_checkpoint_spec(tmp_path):
    checkpoint = ROOT / "agents" / "checkpoints" / "no-attention-paper-s0.pt"
    agent = load_agent(str(checkpoint), seed=3)
    assert agent.name == "no-attention-paper-s0" and agent.seed == 3 and not agent.model.config.attention
    # The trainer writes <run>/model.pt: such checkpoints are named after their run, never all "model".
    for run, stem in (("follownet-paper-train-v0-s0", "model"), ("no-attention-paper-train-v0-s1", "model-200k")):
        (tmp_path / run).mkdir()
        shutil.copy(ROOT / "agents" / "checkpoints" / "follownet-paper-s0.pt", tmp_path / run / f"{stem}.pt")
    assert load_agent(str(tmp_path / "follownet-paper-train-v0-s0" / "model.pt")).name == "follownet-paper-train-v0-s0"
    assert load_agent(str(tmp_path / "no-attention-paper-train-v0-s1" / "model-200k.pt")).name == (
        "no-attention-paper-train-v0-s1-model-200k")
    with pytest.raises(AgentSpecError, match="no such checkpoint file"):
        load_agent(str(tmp_path / "missing.pt"))
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(AgentSpecError, match="bad.pt is not a checkpoint written by agents.train"):
        load_agent(str(tmp_path / "bad.pt"))


def test_cli_language_choice(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run([sys.executable, "-m", "benchmark.evaluate", "--agent", "forward", "--split",
                             "paper-novel-v0", "--language", "blank"], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert result.returncode == 2 and "invalid choice: 'blank'" in result.stderr
    result = subprocess.run([sys.executable, "-m", "benchmark.evaluate", "--agent", "forward", "--split",
                             "paper-novel-v0", "--language", "shuffle", "--episodes", "4", "--no-progress"],
                            capture_output=True, text=True, cwd=tmp_path, env=env)
    assert result.returncode == 0, result.stderr
    log = tmp_path / "results" / "runs" / "forward" / "paper-novel-v0-language-shuffle" / "episodes.jsonl"
    assert [r["language"] for r in read_records(log)] == ["shuffle"] * 4


@pytest.mark.slow
def test_a_trained_agent_follows_its_words(tmp_path):
    """The shipped no-attention agent needs its own direction: shown another
    direction of the house it almost never finishes the episode, and with the words shuffled it
    finishes far fewer."""
    rows = {language: summary["full_success"] for _, _, _, language, summary, _ in run_controls(
        tmp_path, ["paper-newstart-v0"], "paper", ("swap", "shuffle"), ["no-attention"], [0])}
    stored = [r["outcome"] == "full" and "language" not in r for r in read_records(
        ROOT / "results" / "logs" / "no-attention" / "paper-newstart-v0" / "s0" / "episodes.jsonl.gz")]
    full = sum(stored) / len(stored)
    assert full > 0.4 and rows["swap"] < full / 4 and rows["shuffle"] < full / 2, (full, rows)
    assert {r.get("language") for r in stored_records(tmp_path, "swap")} == {"swap"}


def test_bad_arguments_are_refused_on_the_call_before_anything_is_played(tmp_path, capsys):
    from benchmark.controls_cli import main

    with pytest.raises(ValueError, match="the given language is the leaderboard's"):
        run_controls(tmp_path, languages=["swap", "given"])
    with pytest.raises(FileNotFoundError, match="seeds \\[99\\]"):
        run_controls(tmp_path, seeds=[99])  # a generator would raise only when first iterated
    assert main(["--seeds", "99", "--results", str(tmp_path)]) == 2
    assert "error: no per-seed reference checkpoints" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def stored_records(results, language):
    return read_records(results / "logs" / "controls" / language / "no-attention" / "paper-newstart-v0" / "s0" /
                        "episodes.jsonl.gz")


def test_tables_keep_controlled_logs_off_the_leaderboard(novel, tmp_path):
    from benchmark.records import write_records
    from benchmark.tables import write_tables

    given = evaluate(load_agent("oracle"), novel, out=tmp_path / "run-given", progress=False, episodes=20).records
    # A hand-made control log of the first 10 episodes, none of them reached: the control column
    # must show 0 and the given column the same 10 episodes' 100, not all 20 pooled.
    swap = [dict(r, reached=[None] * r["waypoints"], outcome="none", language="swap", shown="elsewhere")
            for r in given[:10]]
    write_records(tmp_path / "logs" / "oracle" / "paper-novel-v0" / "episodes.jsonl.gz", given)
    write_records(tmp_path / "logs" / "controls" / "swap" / "oracle" / "paper-novel-v0" / "episodes.jsonl.gz", swap)
    given[3] = dict(given[3], reached=[None] * given[3]["waypoints"], outcome="none")  # a failure outside the 10
    given[15] = dict(given[15], reached=[None] * given[15]["waypoints"], outcome="none")
    write_records(tmp_path / "logs" / "oracle" / "paper-novel-v0" / "episodes.jsonl.gz", given)
    written = {p.relative_to(tmp_path).as_posix() for p in write_tables(tmp_path)}
    assert "tables/language_controls.md" in written
    rows = [line.split(",") for line in (tmp_path / "leaderboard.csv").read_text().splitlines()]
    oracle = [r for r in rows if r[:2] == ["paper-novel-v0", "oracle"]]
    assert [r[4] for r in oracle] == ["20"] and float(oracle[0][5]) == 0.9  # the swap run is not in it
    line = next(line for line in (tmp_path / "tables" / "language_controls.md").read_text().splitlines()
                if line.startswith("| paper-novel-v0 | oracle |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[2:4] == ["1", "10"] and cells[4].startswith("90.0 [") and cells[5].startswith("0.0 [")
    # Once the controlled logs are gone, so is their table.
    (tmp_path / "logs" / "controls" / "swap" / "oracle" / "paper-novel-v0" / "episodes.jsonl.gz").unlink()
    write_tables(tmp_path)
    assert not (tmp_path / "tables" / "language_controls.md").exists()


def test_tables_refuse_a_results_folder_with_only_controlled_logs(novel, tmp_path):
    from benchmark.records import write_records
    from benchmark.tables import write_tables

    records = evaluate(Recorder(), novel, out=tmp_path / "run", progress=False, episodes=4, language="swap").records
    write_records(tmp_path / "logs" / "controls" / "swap" / "recorder" / "paper-novel-v0" / "episodes.jsonl.gz", records)
    with pytest.raises(FileNotFoundError, match="other than runs under a language control"):
        write_tables(tmp_path)
    assert not (tmp_path / "leaderboard.md").exists()


def test_a_missing_substitute_stops_the_run_before_any_episode(tmp_path):
    from helpers import fixture_split

    split = fixture_split()
    lonely = dataclasses.replace(split, directions={"d1": split.directions["d1"]},
                                 episodes=tuple(e for e in split.episodes if e.direction == "d1"))
    with pytest.raises(ValueError, match="direction 'd1' of split fixture-v0 has no other direction in house"):
        evaluate(Recorder(), lonely, out=tmp_path, progress=False, language="swap")
    assert not (tmp_path / "episodes.jsonl").exists()


def test_shuffle_keeps_words_outside_the_vocabulary_and_always_moves_one():
    from helpers import fixture_split
    from envs.language import Vocabulary, tokenize

    split = fixture_split()
    vocabulary = Vocabulary.from_corpus(["walk to the", "turn around ."])
    s = ShownDirections(split, "shuffle", 0, vocabulary, 16)
    for episode in split.episodes:
        true = tokenize(split.direction_of(episode).text)
        assert sorted(s.text(episode).split()) == sorted(true) and s.text(episode).split() != true
        assert np.array_equal(s.tokens(episode), vocabulary.encode(s.text(episode), 16))
    assert "door" in s.text(split.episodes[0])  # an unknown word is shown as itself, encoded as <unk>
    with pytest.raises(ValueError, match="read-only"):
        s.tokens(split.episodes[0])[0] = 5


def test_shuffle_runs_are_the_same_however_the_houses_are_batched(novel, tmp_path):
    agent = load_agent(str(ROOT / "agents" / "checkpoints" / "no-attention-paper-s0.pt"))
    logs = []
    for houses, robots in ((1, 2), (5, 2)):  # companions fixed by robots per house; houses only batch
        out = tmp_path / f"{houses}x{robots}"
        evaluate(agent, novel, out=out, progress=False, language="shuffle", episodes=24, houses=houses, robots=robots)
        logs.append((out / "episodes.jsonl").read_bytes())
    assert logs[0] == logs[1] and b'"language":"shuffle"' in logs[0]


def test_controls_cli(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    run = [sys.executable, "-m", "benchmark", "controls", "--family", "paper", "--agents", "no-attention",
           "--seeds", "0", "--results", str(tmp_path)]
    bad = subprocess.run(run + ["--splits", "paper-table1-v0", "no-such-v0"], capture_output=True, text=True, env=env)
    assert bad.returncode == 2 and bad.stderr.strip() == (
        "error: unknown split 'no-such-v0'; python -m benchmark splits lists them")
    assert not (tmp_path / "logs").exists()  # refused before anything was played
    good = subprocess.run(run + ["--splits", "paper-table1-v0", "--languages", "swap"], capture_output=True, text=True,
                          env=env)
    assert good.returncode == 0, good.stderr
    assert "paper-table1-v0" in good.stdout and "no-attention s0 swap" in good.stdout
    log = tmp_path / "logs" / "controls" / "swap" / "no-attention" / "paper-table1-v0" / "s0" / "episodes.jsonl.gz"
    assert {r["language"] for r in read_records(log)} == {"swap"} and len(read_records(log)) == 30


class Scribbler(Recorder):
    """A Recorder that notes how its instruction arrays look, then overwrites them in place."""

    def __init__(self) -> None:
        super().__init__()
        self.looks: set[tuple] = set()

    def act(self, observations):
        out = super().act(observations)
        for obs in observations.values():
            tokens = obs["instruction"]
            self.looks.add((type(tokens).__name__, tokens.dtype.str, tokens.shape, tokens.flags.writeable,
                            tokens.flags.c_contiguous, tokens.flags.owndata))
            tokens[:] = 7  # an agent may edit its observation in place
        return out


def test_instructions_look_the_same_in_every_language(novel, tmp_path):
    """The shown tokens are copied into the observation's own buffer: an agent cannot tell a control
    from its flags, and editing the array in place works, and is undone at the next step, in all three."""
    looks = {}
    for language in ("given", "swap", "shuffle"):
        agent = Scribbler()
        evaluate(agent, novel, out=tmp_path / language, progress=False, language=language, episodes=12)
        looks[language] = agent.looks
        control = shown(novel, language)
        for episode in novel.episodes[:12]:  # every step showed the episode's tokens, not the scribbles
            assert agent.tokens[episode.index] == {control.tokens(episode).tobytes()}, (language, episode.index)
    assert len(looks["given"]) == 1 and looks["given"] == looks["swap"] == looks["shuffle"]
    (kind, dtype, shape, writeable, _, _), = looks["given"]
    assert (kind, dtype, shape, writeable) == ("ndarray", np.dtype(np.int64).str, (64,), True)


def test_controls_table_has_the_long_directions_of_splits_that_mix_lengths(tmp_path):
    """The second table scores only the directions of LONG or more steps, every column on the same
    episodes; a split whose directions all have the same number of steps is not in it."""
    from benchmark.records import read_records, write_records
    from benchmark.tables import LONG, controls_table, group_by_language

    logs = Path(__file__).resolve().parents[1] / "results" / "logs"
    paths = []
    for language, folder in (("given", logs), ("swap", logs / "controls" / "swap")):
        for split in ("gen-novel-v0", "paper-novel-v0"):
            records = read_records(folder / "follownet-il" / split / "s0" / "episodes.jsonl.gz")[:60]
            paths.append(tmp_path / language / split / "episodes.jsonl.gz")
            write_records(paths[-1], records)
    text = controls_table(group_by_language(paths))
    first, second = text.split(f"On the directions of {LONG} or more steps")
    assert "| gen-novel-v0 | follownet-il |" in first and "| paper-novel-v0 | follownet-il |" in first
    assert "paper-novel-v0" not in second  # its directions are all two steps
    given = read_records(paths[0])
    swap = read_records(paths[2])
    long_given = [r for r in given if r["waypoints"] >= LONG]
    long_swap = [r for r in swap if r["waypoints"] >= LONG]
    assert 0 < len(long_given) < len(given) and len(long_swap) == len(long_given)
    cells = next(line for line in second.splitlines() if line.startswith("| gen-novel-v0 | follownet-il |"))
    cells = [c.strip() for c in cells.strip("|").split("|")]
    assert cells[2:4] == ["1", str(len(long_given))]
    for cell, records in ((cells[4], long_given), (cells[5], long_swap)):
        assert cell.startswith(f"{100 * sum(r['outcome'] == 'full' for r in records) / len(records):.1f} ["), cell
