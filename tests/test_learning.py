"""Fig. 4a from training logs and Fig. 5 from one played episode."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.learning import attention_episode, fig4a, fig5, read_training_logs, smooth


def test_smoothing_is_a_centred_moving_average_that_shrinks_at_the_ends():
    values = np.array([0.0, 3.0, 6.0, 3.0, 0.0])
    assert np.allclose(smooth(values, 3), [1.5, 3.0, 4.0, 3.0, 1.5])
    assert np.allclose(smooth(values, 1), values) and np.allclose(smooth(values, 99), [2.4] * 5)
    with pytest.raises(ValueError, match="odd window"):
        smooth(values, 4)


def test_learning_curves_from_training_logs(tmp_path):
    rows = ["env_step,updates,wall_time,key,value"]
    for step, value in ((10000, 0.0), (20000, 0.5)):
        rows += [f"{step},1,0.0,eval/episodic_return,{value}", f"{step},1,0.0,eval/full_success,{value}",
                 f"{step},1,0.0,charts/full_success,{value}"]
    for name in ("follownet-paper-train-v0-s0.csv", "follownet-paper-train-v0-s1.csv", "no-attention-gen-train-v0-s0.csv",
                 "no-attention-200k-paper-train-v0-s0.csv", "random-paper-train-v0-s0.csv",
                 "follownet-150k-gen-train-v0-s0.csv"):
        (tmp_path / name).write_text("\n".join(rows) + "\n")
    logs = read_training_logs(tmp_path)
    assert sorted(logs) == ["follownet", "no-attention-200k"] and sorted(logs["follownet"]) == [0, 1]
    assert sorted(read_training_logs(tmp_path, split="gen-train-v0")) == ["follownet-150k", "no-attention"]
    assert logs["follownet"][1]["eval/full_success"] == [(10000, 0.0), (20000, 0.5)]
    assert fig4a(logs, tmp_path / "fig4a.png").stat().st_size > 1000
    # A run 25 times as long as the others: a second row zooms on the short ones.
    import matplotlib.image

    one_row = matplotlib.image.imread(fig4a(logs, tmp_path / "one.png")).shape[0]
    longer = "\n".join(rows + [f"500000,1,0.0,{k},0.1" for k in
                               ("eval/episodic_return", "eval/full_success", "charts/full_success")]) + "\n"
    (tmp_path / "follownet-paper-train-v0-s0.csv").write_text(longer)
    (tmp_path / "follownet-paper-train-v0-s1.csv").write_text(longer)
    two_rows = matplotlib.image.imread(fig4a(read_training_logs(tmp_path), tmp_path / "two.png")).shape[0]
    assert two_rows > 1.8 * one_row


def test_every_curve_of_fig4a_is_in_every_committed_training_log():
    from pathlib import Path

    from benchmark.learning import CURVES

    folder = Path(__file__).resolve().parents[1] / "results" / "training"
    for split in ("paper-train-v0", "gen-train-v0"):
        logs = read_training_logs(folder, split)
        assert logs, split
        for agent, seeds in logs.items():
            for seed, series in seeds.items():
                for key, _ in CURVES:
                    assert len(series.get(key, [])) >= 5, (split, agent, seed, key)


def test_runs_logged_at_their_own_frames_are_aligned_by_interpolation():
    from benchmark.learning import aligned

    # seeds log when an update passes each mark: a few frames apart, never the same numbers
    a = [(100, 0.1), (200, 0.2), (300, 0.3)]
    b = [(90, 0.0), (210, 0.4), (305, 0.5)]
    steps, values = aligned([a, b])
    assert steps.tolist() == [100, 200, 300]
    np.testing.assert_allclose(values, [[0.1, 0.2, 0.3], [0.0 + 0.4 * 10 / 120, 0.4 * 110 / 120, 0.4 + 0.1 * 90 / 95]])
    short = [(100, 0.0), (120, 1.0)]  # a run cut short: only the range every run covers
    assert aligned([a, short])[0].tolist() == [100]
    assert aligned([a, []])[0].size == 0


def test_every_curve_of_the_imitation_figure_is_drawn_from_the_committed_logs():
    from pathlib import Path

    from benchmark.learning import IL_CURVES, aligned, read_il_logs

    logs = read_il_logs(Path(__file__).resolve().parents[1] / "results" / "training")
    assert sorted(logs) == ["follownet-il", "no-attention-il"]
    for agent, seeds in logs.items():
        assert sorted(seeds) == [0, 1, 2], agent
        for key, _ in IL_CURVES:
            steps, values = aligned([series.get(key, []) for series in seeds.values()])
            assert len(steps) >= 5 and values.shape == (3, len(steps)), (agent, key)


def test_attention_of_one_episode_sums_to_one_over_the_direction(tmp_path):
    tokens, attention, outcome = attention_episode(None, "paper-table1-v0", 0)
    assert attention.shape[1] == len(tokens) and len(attention) >= 1
    assert np.allclose(attention.sum(1), 1.0, atol=1e-5)
    assert outcome in ("full", "partial", "none")
    assert fig5(None, "paper-table1-v0", 0, tmp_path / "fig5.png").stat().st_size > 1000


def test_held_out_table_means_each_quarter_after_the_first_200k_steps():
    from benchmark.learning import held_out_table

    def run(end):
        points = [(step, step / 1_000_000 - 0.2) for step in range(100_000, end + 1, 100_000)]
        return {"eval/full_success": points}

    logs = {"follownet": {0: run(1_000_000)}, "follownet-200k": {0: run(200_000)}}
    text = held_out_table({"gen-train-v0": {"no-attention": {3: run(600_000)}}, "paper-train-v0": logs})
    # quarters of (200k, 1M]: evaluations at 300k+400k, 500k+600k, 700k+800k, 900k+1M (values 0.1 ... 0.8)
    paper = "| paper-train-v0 | paper-novel-v0 | follownet | 0 | 200,000-1,000,000 | 15.0 | 35.0 | 55.0 | 75.0 | 45.0 |"
    # quarters of (200k, 600k]: one evaluation each, at 300k, 400k, 500k, 600k
    gen = "| gen-train-v0 | gen-novel-v0 | no-attention | 3 | 200,000-600,000 | 10.0 | 20.0 | 30.0 | 40.0 | 25.0 |"
    assert paper in text and gen in text and text.index(paper) < text.index(gen)  # the paper's runs first
    assert "follownet-200k" not in text  # no steps after the first 200k
    assert held_out_table({"paper-train-v0": {"follownet-200k": {0: run(200_000)}}}) is None


def test_committed_held_out_table_is_what_the_committed_training_logs_give():
    from pathlib import Path

    from benchmark.learning import FIG4A_FILES, HELD_OUT_TABLE, held_out_table

    results = Path(__file__).resolve().parents[1] / "results"
    text = held_out_table({split: read_training_logs(results / "training", split) for split in FIG4A_FILES})
    assert text is not None and "| paper-train-v0 | paper-novel-v0 | no-attention | 2 |" in text
    assert (results / HELD_OUT_TABLE).read_text() == text, "results/tables/held_out.md is stale: run python -m benchmark learning"


@pytest.mark.parametrize("argv, message", [
    (["--split", "nosuch"], "--split: unknown split 'nosuch'"),
    (["--episode", "100000"], "--episode 100000: paper-novel-v0 has episodes 0 to "),
    (["--checkpoint", "no/such/model.pt"], "--checkpoint: no such file no/such/model.pt"),
])
def test_learning_command_refuses_bad_arguments_before_writing_anything(argv, message, tmp_path, capsys):
    import shutil
    from pathlib import Path

    from benchmark.learning import main

    training = tmp_path / "training"
    training.mkdir()
    log = Path(__file__).resolve().parents[1] / "results" / "training" / "follownet-paper-train-v0-s0.csv"
    shutil.copy(log, training / log.name)  # a log that would draw Fig. 4a and the held-out table
    assert main(["--results", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1
    written = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*"))
    assert written == ["training", f"training/{log.name}"]  # no figure, no held-out table
