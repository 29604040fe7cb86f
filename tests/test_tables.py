"""Leaderboard tables: built from made-up logs, byte-identical on rebuild, numbers traceable."""

from __future__ import annotations

import pytest

from benchmark import tables as T
from benchmark.records import RecordError, read_records, write_records
from helpers import rec


#: The made-up logs' standard runs: paper-novel-v0 of 4 episodes, gen-unseen-v0 of 3.
STANDARDS = {"paper-novel-v0": T.Standard(frozenset(range(4)), 2), "gen-unseen-v0": T.Standard(frozenset(range(3)), 3)}


@pytest.fixture
def results(tmp_path, monkeypatch):
    monkeypatch.setattr(T, "split_standards", lambda names: {n: STANDARDS[n] for n in names if n in STANDARDS})
    logs = tmp_path / "logs"
    # oracle: 4/4 full; random: 1 full, 1 partial, 2 none; follownet: two seeds, 3/4 and 1/4 full.
    write_records(logs / "oracle/paper-novel-v0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "oracle", i, "full") for i in range(4)])
    write_records(logs / "random/paper-novel-v0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "random", i, o) for i, o in enumerate(["none", "full", "partial", "none"])])
    for seed, outs in ((0, ["full", "full", "full", "none"]), (1, ["full", "none", "none", "none"])):
        write_records(logs / f"follownet/paper-novel-v0/seed{seed}/episodes.jsonl.gz",
                      [rec("paper-novel-v0", "follownet", i, o, seed) for i, o in enumerate(outs)])
    write_records(logs / "oracle/gen-unseen-v0/episodes.jsonl",
                  [rec("gen-unseen-v0", "oracle", i, "full") for i in range(3)])
    return tmp_path


def test_tables_are_byte_identical_and_complete(results):
    first = T.write_tables(results)
    contents = {p: p.read_bytes() for p in first}
    second = T.write_tables(results)
    assert first == second and {p: p.read_bytes() for p in second} == contents
    names = sorted(p.relative_to(results).as_posix() for p in first)
    assert names == ["leaderboard.csv", "leaderboard.md", "tables/gen-unseen-v0.md", "tables/paper-novel-v0.md",
                     "tables/seeds.md"]


def test_seeds_table_lists_each_seed_and_their_mean(results):
    T.write_tables(results)
    text = (results / T.SEEDS_TABLE).read_text()
    assert "| agent | seed | gen-unseen-v0 | paper-novel-v0 |" in text
    # follownet: seeds 0 and 1 at 3/4 and 1/4 on paper-novel-v0, not played on gen-unseen-v0; one-seed agents are left out
    assert "| follownet | 0 | — | 75.0 |\n| follownet | 1 | — | 25.0 |\n| follownet | mean | — | 50.0 |" in text
    assert "| oracle |" not in text and "| random |" not in text
    # the mean is the leaderboard's cell
    assert "| follownet | 2 | 8 | 50.0 [0.0, 100.0]" in (results / "tables/paper-novel-v0.md").read_text()
    # with one seed left, the table goes
    import shutil

    shutil.rmtree(results / "logs/follownet/paper-novel-v0/seed1")
    for stale in (T.CONTROLS_TABLE, T.COVERAGE_TABLE):  # left from logs that are gone too
        (results / stale).write_text("stale\n")
    written = T.write_tables(results)
    for optional in (T.SEEDS_TABLE, T.CONTROLS_TABLE, T.COVERAGE_TABLE):
        assert results / optional not in written and not (results / optional).exists()


def test_numbers_in_the_tables(results):
    T.write_tables(results)
    md = (results / "leaderboard.md").read_text()
    table = (results / "tables/paper-novel-v0.md").read_text()
    # random: 1/4 full with Wilson [4.6, 69.9]; 1/4 partial; 2/4 none.
    assert "| random | 1 | 4 | 25.0 [4.6, 69.9] | 25.0 [4.6, 69.9] | 50.0 [15.0, 85.0] |" in table
    # follownet: mean over two seeds of 75% and 25%; the t interval 50 +- 12.706 * 0.3536 / sqrt(2)
    # = 50 +- 317.6 is clipped to [0, 100].
    assert "| follownet | 2 | 8 | 50.0 [0.0, 100.0]" in table
    assert "| paper: follownet | — | 100 | 52.0 | 9.0 | 39.0 | — | — | — |" in table
    assert "| paper: no-attention | — | 100 | 40.0 | 15.0 | 45.0 |" in table
    rows = [line.split(" | ")[0] for line in table.splitlines() if line.startswith("| ") and "agent" not in line]
    assert rows[:3] == ["| oracle", "| random", "| follownet"]
    assert md.index("## gen-unseen-v0") < md.index("## paper-novel-v0")
    csv = (results / "leaderboard.csv").read_text().splitlines()
    assert csv[0].startswith("split,agent,source,seeds,episodes,full_success,full_success_lo")
    assert any(line.startswith("paper-novel-v0,oracle,measured,1,4,1.000000,") for line in csv)
    assert any(line.startswith("IQM(2 splits),oracle,aggregate,,,1.000000,1.000000,1.000000") for line in csv)


def test_duplicate_episode_is_an_error(results):
    write_records(results / "logs/copy/episodes.jsonl.gz", [rec("paper-novel-v0", "oracle", 0, "full")])
    with pytest.raises(RecordError, match="episode 0 of split 'paper-novel-v0', agent 'oracle', seed 0 is also in"):
        T.write_tables(results)


def test_runs_are_scratch_unless_asked(results):
    write_records(results / "runs/x/paper-novel-v0/episodes.jsonl", [rec("paper-novel-v0", "x", 0, "full")])
    T.write_tables(results)
    assert "| x |" not in (results / "leaderboard.md").read_text()
    T.write_tables(results, include_runs=True)
    assert "| x |" in (results / "leaderboard.md").read_text()


def test_no_logs(tmp_path):
    with pytest.raises(FileNotFoundError, match="no episode logs"):
        T.write_tables(tmp_path)


def test_figures_are_drawn(results):
    from benchmark.figures import draw_figures

    written = draw_figures(results, splits=["paper-novel-v0"])
    assert sorted(p.name for p in written) == [
        "fig4b_waypoint_fraction.png", "fig6_success_per_word.png", "fig7a_steps_successful.png",
        "fig7b_turning.png", "fig7c_success_vs_waypoints.png",
    ]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size < 200_000 for p in written)


def test_figures_leave_out_the_reference_variants_unless_asked(results):
    from benchmark.figures import draw_figures, figure_agents

    assert figure_agents(["oracle", "follownet", "follownet-greedy", "no-attention-200k", "my-agent",
                          "no-attention-gen-150k-greedy", "no-attention", "follownet-gen", "follownet-il",
                          "follownet-il-norule", "no-attention-il"]) == [
        "oracle", "follownet", "my-agent", "no-attention", "follownet-il", "no-attention-il"]
    write_records(results / "logs/follownet-greedy/paper-novel-v0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "follownet-greedy", i, "none") for i in range(4)])
    import matplotlib.image

    default = draw_figures(results, splits=["paper-novel-v0"])
    one = {p.name: p.read_bytes() for p in default}
    picked = draw_figures(results, splits=["paper-novel-v0"], agents=["oracle", "random", "follownet"])
    assert {p.name: p.read_bytes() for p in picked} == one  # the -greedy row was left out of the default
    chosen = draw_figures(results, splits=["paper-novel-v0"], agents=["oracle", "follownet-greedy"])
    assert {p.name: p.read_bytes() for p in chosen} != one
    assert matplotlib.image.imread(chosen[0]).shape[0] > 100
    with pytest.raises(FileNotFoundError, match="no episode logs of agent 'nobody'.*logged: oracle, random"):
        draw_figures(results, agents=["nobody"])
    with pytest.raises(FileNotFoundError, match="no episode logs of split 'paper-novel-v9'.*logged: .*paper-novel-v0"):
        draw_figures(results, splits=["paper-novel-v0", "paper-novel-v9"])


def test_committed_tables_are_what_the_committed_logs_give():
    """results/leaderboard.* and results/tables/ are exactly `python -m benchmark tables` of results/logs/."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "results"
    built = T.build_all(T.group_by_language(T.find_logs(root)))
    assert built, "no logs under results/logs"
    for name, text in built.items():
        assert (root / name).read_text() == text, f"results/{name} is stale: run python -m benchmark tables"
    for optional in (T.CONTROLS_TABLE, T.COVERAGE_TABLE, T.SEEDS_TABLE):
        if optional not in built:
            assert not (root / optional).exists(), f"results/{optional} has no logs left"


def cells(line):
    return [c.strip() for c in line.strip().strip("|").split("|")]


def test_runs_that_are_not_the_splits_standard_are_marked_and_left_out_of_the_iqm(tmp_path):
    logs = tmp_path / "logs"
    # follownet: standard on gen-unseen-v0 (3/3 full); on paper-novel-v0 seed 1 has 2 of the 4 episodes.
    write_records(logs / "follownet/gen-unseen-v0/episodes.jsonl.gz",
                  [rec("gen-unseen-v0", "follownet", i, "full") for i in range(3)])
    write_records(logs / "follownet/paper-novel-v0/s0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "follownet", i, "none") for i in range(4)])
    write_records(logs / "follownet/paper-novel-v0/s1/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "follownet", i, "none", 1) for i in range(2)])
    # random: every episode of paper-novel-v0, but one robot per house instead of the split's 2.
    write_records(logs / "random/paper-novel-v0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "random", i, "full", robots=1) for i in range(4)])
    # turn-at-wall: a standard run (records without robots: the split's default)
    write_records(logs / "turn-at-wall/paper-novel-v0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "turn-at-wall", i, "full" if i else "none") for i in range(4)])
    T.write_tables(tmp_path, standards=STANDARDS)
    md = (tmp_path / "leaderboard.md").read_text()
    lines = md.splitlines()
    head = lines.index("## Full success by split") + 2
    end = lines.index("", head)
    board = {cells(line)[0]: cells(line) for line in lines[head + 2:end]}
    assert board["follownet"][1:] == ["100.0", "0.0 †", "100.0 [100.0, 100.0] (1 split)"]  # the IQM is gen-unseen's
    assert board["random"][1:] == ["—", "100.0 †", "— (0 splits)"]
    assert board["turn-at-wall"][1:3] == ["—", "75.0"] and board["turn-at-wall"][3].endswith(" (1 split)")
    assert ("† not the split's standard run, so not in the IQM across splits: random on paper-novel-v0 (1 robot per"
            " house instead of the split's 2); follownet on paper-novel-v0 (seed 1: 2 of the split's 4 episodes).") in md
    table = (tmp_path / "tables/paper-novel-v0.md").read_text()
    rows = {cells(line)[0]: cells(line) for line in table.splitlines() if line.startswith("| ") and "agent" not in line}
    assert {"random †", "turn-at-wall", "follownet †"} <= set(rows) and rows["follownet †"][1:3] == ["2", "6"]
    assert ("† not the split's standard run, so not in the IQM across splits: random (1 robot per house instead of"
            " the split's 2); follownet (seed 1: 2 of the split's 4 episodes).") in table
    assert "## paper-novel-v0" in md and "| random † |" in md.split("## paper-novel-v0")[1]
    assert "| follownet |" in (tmp_path / "tables/gen-unseen-v0.md").read_text()  # standard there: no mark
    csv = (tmp_path / "leaderboard.csv").read_text().splitlines()
    assert csv[0].endswith(",notes")
    assert any(line.startswith("paper-novel-v0,random,measured,1,4,") and
               line.endswith(",not standard: 1 robot per house instead of the split's 2") for line in csv)
    assert any(line.startswith("gen-unseen-v0,follownet,measured,") and line.endswith(",") for line in csv)
    assert all(len(line.split(",")) == len(csv[0].split(",")) for line in csv)


def test_privileged_agents_are_named_so_in_every_leaderboard_table(tmp_path):
    logs = tmp_path / "logs"
    write_records(logs / "oracle/paper-novel-v0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "oracle", i, "full", privileged=True) for i in range(4)])
    write_records(logs / "random/paper-novel-v0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "random", i, "none") for i in range(4)])
    T.write_tables(tmp_path, standards=STANDARDS)
    md = (tmp_path / "leaderboard.md").read_text()
    table = (tmp_path / "tables/paper-novel-v0.md").read_text()
    assert "| oracle (privileged) | 100.0 | 100.0 [100.0, 100.0] (1 split) |" in md
    assert "| oracle (privileged) | 1 | 4 | 100.0 [" in table and "| oracle (privileged) | 1 | 4 |" in md
    assert "| random | 1 | 4 | 0.0 [" in table and "random (privileged)" not in md
    note = "(privileged): an agent given the house, its start pose, the waypoints and every robot's pose"
    assert note in md and note in table and "†" not in md
    csv = (tmp_path / "leaderboard.csv").read_text()
    assert "paper-novel-v0,oracle,measured,1,4," in csv and ",privileged\n" in csv
    assert "\nIQM(1 split),oracle,aggregate,,,1.000000," in csv and "splits)" not in csv  # one split: singular


def test_agents_played_in_process_are_named_so_in_every_leaderboard_table(tmp_path):
    logs = tmp_path / "logs"
    write_records(logs / "mine/paper-novel-v0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "mine", i, "full", isolation="in-process") for i in range(4)])
    write_records(logs / "random/paper-novel-v0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "random", i, "none") for i in range(4)])
    T.write_tables(tmp_path, standards=STANDARDS)
    md = (tmp_path / "leaderboard.md").read_text()
    table = (tmp_path / "tables/paper-novel-v0.md").read_text()
    assert "| mine (in-process) | 100.0 |" in md and "| mine (in-process) | 1 | 4 | 100.0 [" in table
    assert "| random | 1 | 4 | 0.0 [" in table and "random (in-process)" not in md
    note = "(in-process): an agent that is not the project's, played in the evaluator's own process"
    assert note in md and note in table and "(privileged):" not in md
    assert "paper-novel-v0,mine,measured,1,4," in (tmp_path / "leaderboard.csv").read_text()
    assert ",in-process\n" in (tmp_path / "leaderboard.csv").read_text()


def test_standards_default_to_the_registered_splits(tmp_path):
    logs = tmp_path / "logs"
    write_records(logs / "forward/paper-table1-v0/episodes.jsonl.gz",
                  [rec("paper-table1-v0", "forward", i, "none") for i in range(30)])  # the split's 30 episodes
    write_records(logs / "random/paper-table1-v0/episodes.jsonl.gz",
                  [rec("paper-table1-v0", "random", i, "none") for i in range(29)])
    write_records(logs / "random/my-split-v0/episodes.jsonl.gz", [rec("my-split-v0", "random", 0, "none")])
    T.write_tables(tmp_path)
    md = (tmp_path / "leaderboard.md").read_text()
    assert "| forward | — | 0.0 | 0.0 [0.0, 0.0] (1 split) |" in md
    assert "| random | 0.0 † | 0.0 † | — (0 splits) |" in md
    assert ("random on my-split-v0 (split not registered so its episode set is unknown); random on paper-table1-v0"
            " (29 of the split's 30 episodes)") in md


def test_one_function_writes_the_nonstandard_footnote_of_the_leaderboard_and_of_a_split():
    marked = {("paper-novel-v0", "follownet"): "seed 1: 2 of the split's 4 episodes",
              ("paper-novel-v0", "random"): "1 robot per house instead of the split's 2",
              ("gen-unseen-v0", "my-agent"): "2 of the split's 3 episodes"}
    head = "† not the split's standard run, so not in the IQM across splits: "
    # by split, then in leaderboard order (random before follownet)
    assert T.nonstandard_note(marked, name_splits=True) == head + (
        "my-agent on gen-unseen-v0 (2 of the split's 3 episodes); random on paper-novel-v0 (1 robot per house"
        " instead of the split's 2); follownet on paper-novel-v0 (seed 1: 2 of the split's 4 episodes).")
    one_split = {key: why for key, why in marked.items() if key[0] == "paper-novel-v0"}
    assert T.nonstandard_note(one_split) == head + (
        "random (1 robot per house instead of the split's 2); follownet (seed 1: 2 of the split's 4 episodes).")
    assert T.nonstandard_note({}) is None and T.nonstandard_note({}, name_splits=True) is None
    # split_table's footnote is that function's, of the agents in the table
    scores = {"random": T.score({0: [rec("paper-novel-v0", "random", 0, "none")]})}
    lines = T.split_table("paper-novel-v0", scores, [], {"random": "1 of the split's 4 episodes"})
    assert lines[-2:] == ["", head + "random (1 of the split's 4 episodes)."]


def test_fig6_leaves_out_privileged_agents_unless_asked(tmp_path):
    from benchmark.figures import draw_figures, fig6_agents

    from benchmark import metrics as M

    # 6 episodes of one direction: each of its words is in >= 5 episodes, so Fig. 6 draws bars for them
    oracle = [rec("paper-novel-v0", "oracle", i, "full", privileged=True) for i in range(6)]
    random = [rec("paper-novel-v0", "random", i, "none") for i in range(6)]
    assert M.by_word(oracle, min_count=5) and M.by_word(random, min_count=5)
    groups = {("paper-novel-v0", "oracle"): {0: oracle}, ("paper-novel-v0", "random"): {0: random}}
    assert fig6_agents(["oracle", "random", "follownet"], groups) == ["random", "follownet"]
    assert fig6_agents(["oracle", "random"], {("paper-novel-v0", "oracle"): {0: random}}) == ["oracle", "random"]
    write_records(tmp_path / "logs/oracle/paper-novel-v0/episodes.jsonl.gz", oracle)
    write_records(tmp_path / "logs/random/paper-novel-v0/episodes.jsonl.gz", random)
    default = {p.name: p.read_bytes() for p in draw_figures(tmp_path, splits=["paper-novel-v0"])}
    asked = {p.name: p.read_bytes() for p in draw_figures(tmp_path, splits=["paper-novel-v0"],
                                                          agents=["oracle", "random"])}
    # the oracle is in every figure by default but Fig. 6, and in Fig. 6 too when named
    assert default.keys() == asked.keys()
    assert [name for name in default if default[name] != asked[name]] == ["fig6_success_per_word.png"]


def test_benchmark_tables_refuses_a_forged_record_naming_its_file_and_line(tmp_path):
    """A true record of the committed logs with its outcome forged: the tables command checks every
    record against its split before counting it (records.py's own checks pass: the fields agree)."""
    from pathlib import Path

    true = read_records(Path("results/logs/turn-at-wall/paper-novel-v0/episodes.jsonl.gz"))
    failed = next(i for i, r in enumerate(true) if r["outcome"] != "full")
    forged = [dict(r) for r in true]
    forged[failed].update(reached=[1] * forged[failed]["waypoints"], outcome="full",
                          **{"return": round(0.05 * (forged[failed]["waypoints"] - 1) + 1.0, 6)})
    log = tmp_path / "logs/turn-at-wall/paper-novel-v0/episodes.jsonl.gz"
    write_records(log, forged)
    with pytest.raises(RecordError, match=rf"{log}:{failed + 1}: "):
        T.write_tables(tmp_path, verify=True)
    assert T.main(["--results", str(tmp_path)]) == 1
    T.write_tables(tmp_path)  # without verify the forged record counts: what --no-verify risks
    assert "| turn-at-wall |" in (tmp_path / "leaderboard.md").read_text()
