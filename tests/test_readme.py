"""README's results tables: generated from results/leaderboard.md, and the committed README is current."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmark import readme as R
from benchmark import tables as T
from benchmark.experiments import load_experiments
from benchmark.records import write_records
from helpers import rec

ROOT = Path(__file__).resolve().parents[1]
README = "intro\n\n{baselines}\n\nbetween\n\n{reference}\n\nend\n"


def blocks(baselines: str = "old", reference: str = "old") -> str:
    out = {}
    for name, body in (("baselines", baselines), ("reference", reference)):
        begin, end = R._markers(name)
        out[name] = f"{begin}\n{body}\n{end}"
    return README.format(**out)


@pytest.fixture
def board(tmp_path) -> R.Leaderboard:
    """A leaderboard of every README split (each of 4 episodes): oracle 1 seed (privileged), follownet
    2 seeds (3/4 and 1/4 full), no-attention 1 seed on one split only, of 2 of its 4 episodes."""
    logs = tmp_path / "logs"
    for split in R.README_SPLITS:
        write_records(logs / f"oracle/{split}/episodes.jsonl.gz",
                      [rec(split, "oracle", i, "full", privileged=True) for i in range(4)])
        for seed, outs in ((0, ["full", "full", "full", "none"]), (1, ["full", "none", "none", "none"])):
            write_records(logs / f"follownet/{split}/s{seed}/episodes.jsonl.gz",
                          [rec(split, "follownet", i, o, seed) for i, o in enumerate(outs)])
    write_records(logs / "no-attention/paper-novel-v0/episodes.jsonl.gz",
                  [rec("paper-novel-v0", "no-attention", i, o) for i, o in enumerate(["full", "none"])])
    T.write_tables(tmp_path, standards={split: T.Standard(frozenset(range(4)), 2) for split in R.README_SPLITS})
    return R.parse_leaderboard((tmp_path / "leaderboard.md").read_text())


def test_rows_are_the_leaderboards_cells(board):
    text = R.update_readme(blocks(), board)
    baselines = text.split(R._markers("baselines")[0])[1].split(R._markers("baselines")[1])[0]
    reference = text.split(R._markers("reference")[0])[1].split(R._markers("reference")[1])[0]
    assert "| agent | paper-novel-v0 | paper-newstart-v0 |" in baselines
    # one seed: the value alone; the IQM cell as the leaderboard gives it
    assert ("| oracle (privileged) | 100.0 | 100.0 | 100.0 | 100.0 | 100.0 | 100.0 | 100.0 | 100.0 [100.0, 100.0]"
            " (7 splits) |") in baselines
    assert "| paper: follownet | 52.0 | 54.0 | — |" in baselines
    assert "| paper: no-attention | 40.0 | — |" in baselines
    # two seeds: the mean with the t interval (clipped), and the seed count in the label
    assert "| follownet (2 seeds) | 50.0 [0.0, 100.0] | 50.0 [0.0, 100.0] |" in reference
    # an agent played on one split only: its other cells are dashes; 2 of the split's 4 episodes are
    # not its standard run: the cell keeps the leaderboard's †, and the IQM has no split left
    assert "| no-attention (1 seed) | 50.0 † | — | — | — | — | — | — | — (0 splits) |" in reference
    assert "oracle" not in reference and "follownet" not in baselines.replace("paper: follownet", "")
    assert text.startswith("intro\n\n") and "\n\nbetween\n\n" in text and text.endswith("\n\nend\n")
    assert R.update_readme(text, board) == text  # idempotent


def test_readme_rows_are_leaderboard_agents():
    """Every agent README's tables name is one the leaderboard orders (a renamed agent fails here, not
    as a silently missing row), and the reference table leaves the variants to leaderboard.md."""
    assert set(R.BASELINES) | set(R.REFERENCE) <= set(load_experiments().agent_order)
    assert not set(R.BASELINES) & set(R.REFERENCE)
    assert not [a for a in R.REFERENCE if a.endswith(("-greedy", "-norule", "-200k", "-150k"))]


def test_missing_or_doubled_markers_are_named(board):
    begin, end = R._markers("reference")
    with pytest.raises(R.ReadmeError, match=r"docs/README.md: needs exactly one .*reference.*found 0 begin and 1 end"):
        R.update_readme(blocks().replace(begin, ""), board, "docs/README.md")
    with pytest.raises(R.ReadmeError, match="found 2 begin and 2 end"):
        R.update_readme(blocks() + f"{begin}\nx\n{end}\n", board)
    with pytest.raises(R.ReadmeError, match="found 2 begin and 1 end"):  # a stray marker would swallow text
        R.update_readme(f"{begin}\nKEEP ME\n" + blocks(), board)
    swapped = blocks().replace(begin, "@@").replace(end, begin).replace("@@", end)
    with pytest.raises(R.ReadmeError, match="found 1 begin and 1 end markers, the end first"):
        R.update_readme(swapped, board)


def test_a_table_after_a_splits_table_is_not_read_as_its_rows(board, tmp_path):
    """A second table of the same header after a split's table, with no heading between them, is
    not that split's: the split's table ends at its first non-table line."""
    text = (tmp_path / "leaderboard.md").read_text()
    head = text.index("## paper-novel-v0")
    header = text.index("| agent | seeds |", head)
    end = text.index("\n\n", header)
    table = text[header:end].splitlines()
    other = [table[0], table[1], "| follownet | 1 | 100 | 99.9 |" + " x |" * (len(R._cells(table[0])) - 4)]
    extra = text[:end] + "\n\n" + "\n".join(other) + text[end:]
    assert R.parse_leaderboard(extra).full == board.full and R.parse_leaderboard(extra).seeds == board.seeds
    glued = text[:end] + "\n" + other[2] + text[end:]  # the same row inside the table is read
    assert R.parse_leaderboard(glued).full["follownet"]["paper-novel-v0"] == "99.9"


def test_leaderboard_without_its_table_is_an_error():
    with pytest.raises(R.ReadmeError, match="lb.md: no '## Full success by split'"):
        R.parse_leaderboard("# Leaderboard\n", "lb.md")


def test_leaderboard_without_a_split_readme_shows_is_named(board, tmp_path):
    lines = (tmp_path / "leaderboard.md").read_text().splitlines()
    head = next(i for i in range(lines.index("## Full success by split"), len(lines)) if lines[i].startswith("| agent |"))
    lines[head] = lines[head].replace("| gen-unseen-v0 |", "| gen-unseen-v9 |")
    with pytest.raises(R.ReadmeError, match=rf"lb.md:{head + 1}: .* no column for gen-unseen-v0"):
        R.parse_leaderboard("\n".join(lines), "lb.md")


def test_check_reports_and_leaves_the_file(board, tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(blocks())
    leaderboard = str(tmp_path / "leaderboard.md")
    assert R.main(["--readme", str(readme), "--leaderboard", leaderboard, "--check"]) == 1
    assert readme.read_text() == blocks()
    assert "-old" in capsys.readouterr().err
    assert R.main(["--readme", str(readme), "--leaderboard", leaderboard]) == 0
    assert readme.read_text() == R.update_readme(blocks(), board)
    assert R.main(["--readme", str(readme), "--leaderboard", leaderboard, "--check"]) == 0


def test_committed_readme_tables_are_the_committed_leaderboards():
    """README.md's tables are `python -m benchmark readme` of results/leaderboard.md (which
    test_tables checks against the logs)."""
    board = R.parse_leaderboard((ROOT / "results/leaderboard.md").read_text())
    text = (ROOT / "README.md").read_text()
    assert R.update_readme(text, board) == text, "README.md's tables are stale: run python -m benchmark readme"
    assert "| follownet (" in text and "| follownet-il (" in text and "| turn-at-wall |" in text


def _anchors(text: str) -> set[str]:
    """GitHub's anchors of a Markdown page's headings (a repeated heading gets ``-1``, ``-2``, ...)."""
    import re

    seen: dict[str, int] = {}
    for heading in re.findall(r"^#+ +(.+?) *$", re.sub(r"```.*?```", "", text, flags=re.S), flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")
        seen[slug] = seen.get(slug, -1) + 1
        if seen[slug]:
            seen[f"{slug}-{seen[slug]}"] = 0
    return set(seen)


def test_committed_readme_links_resolve():
    """Every relative link of README.md and docs/*.md names a file of the checkout, and a link to a
    heading of a Markdown page names one that page has."""
    import re

    broken = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target, anchor in re.findall(r"\]\(([^)#\s]*)(?:#([^)\s]*))?\)", page.read_text()):
            if "://" in target or target.startswith("mailto:"):
                continue
            path = (page.parent / target) if target else page
            if not path.exists():
                broken.append(f"{page.relative_to(ROOT)}: {target}")
            elif anchor and path.suffix == ".md" and anchor not in _anchors(path.read_text()):
                broken.append(f"{page.relative_to(ROOT)}: {target}#{anchor}")
    assert not broken, "links to missing files or headings: " + ", ".join(broken)
