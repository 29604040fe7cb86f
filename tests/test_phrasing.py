"""``benchmark.phrasing``: which step texts' patterns the grounded generator can say."""

from __future__ import annotations

from benchmark.phrasing import in_reach, main, phrasing_share
from envs.tasks.splits import load_split


def test_every_generated_step_is_in_the_generators_reach():
    texts = [step.text for d in load_split("gen-train-v0").directions.values() for step in d.steps]
    assert len(texts) > 1000 and all(in_reach(t) for t in texts)


def test_hand_written_patterns_outside_the_lexicon_are_not():
    assert in_reach("Then turn left and go through the door in front of you.")
    assert in_reach("and go through the doorway in front of you.")
    assert not in_reach("Take the last door on the left.")  # no "last" in the lexicon
    assert not in_reach("Go to the end of the hall and turn right,")
    assert not in_reach("turn left and go through the door in front of you and dance")


def test_the_share_counts_distinct_texts_and_occurrences(capsys):
    distinct, occurrences, missing = phrasing_share(["turn left.", "turn left.", "take the last door on the left."])
    assert (distinct, round(occurrences, 3), missing) == (0.5, 0.667, ["take the last door on the left."])
    assert main([]) == 0
    assert "paper-train-v0 (v1 lexicon): 21.3% of its 155 distinct step texts and 36.7% of its 207 steps" in \
        capsys.readouterr().out
    assert main(["--lexicon", "wide"]) == 0
    assert "(wide lexicon): 34.8% of its 155 distinct step texts and 48.8%" in capsys.readouterr().out


def test_the_wide_lexicon_reaches_the_paper_phrases_it_was_made_for():
    for text in ("Leave the bathroom and turn right,", "then take the first door on the left.",
                 "and turn left, then go straight through the doorway in front of you."):
        assert in_reach(text, "wide") and not in_reach(text), text
    texts = [step.text for d in load_split("gen-train-v0").directions.values() for step in d.steps]
    assert all(in_reach(t, "wide") for t in texts)  # the wide lexicon holds the first
