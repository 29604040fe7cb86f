"""Episode records: schema checks, byte-stable writing, atomic files and readable errors."""

from __future__ import annotations

import gzip
import json

import pytest

from benchmark.records import (
    RecordError,
    append_record,
    dumps_record,
    make_record,
    read_records,
    validate_record,
    write_atomic,
    write_or_remove,
    write_records,
)


def record(episode: int = 0, reached=(2, None), path=None, **extra):
    path = path or [[1, 1, 0], [1, 1, 1], [1, 2, 1]]
    return make_record(
        split="toy-v0", episode=episode, house="h", direction="d0", text="go ahead, then stop.",
        start=path[0], reached=list(reached), path=path, shortest=2, bumps=0, return_=0.05,
        agent="forward", version="0.1.0", seed=0, **extra,
    )


def test_make_record_derives_fields():
    r = record()
    assert r["waypoints"] == 2 and r["steps"] == 2 and r["outcome"] == "partial"
    assert record(reached=(1, 2))["outcome"] == "full"
    assert record(reached=(None, None))["outcome"] == "none"
    assert validate_record(r) is r


def test_dumps_is_schema_ordered_and_compact():
    line = dumps_record(record(reference=[[1, 1], [1, 2]]))
    keys = list(json.loads(line))
    assert keys[:3] == ["split", "episode", "house"] and keys[-1] == "reference"
    assert ", " not in line.replace("go ahead, then", "")


@pytest.mark.parametrize(
    "change, message",
    [
        ({"episode": -1}, "'episode'"),
        ({"outcome": "full"}, "'outcome' is 'full'"),
        ({"steps": 5}, "'path' has 3 poses but 'steps' is 5"),
        ({"reached": [1]}, "'reached' has 1 entries"),
        ({"start": [1, 1]}, "'start'"),
        ({"return": float("nan")}, "'return'"),
    ],
)
def test_validate_names_the_field(change, message):
    r = record()
    r.update(change)
    with pytest.raises(RecordError, match=message.replace("[", r"\[").replace("(", r"\(")):
        validate_record(r, "where")


@pytest.mark.parametrize(
    "path, ok",
    [
        ([[1, 1, 0], [1, 1, 1], [1, 2, 1]], True),
        ([[1, 1, 0], [1, 1, True], [1, 2, 1]], False),  # a bool is not a heading
        ([[1, 1, 0], [1, 1, 1.0], [1, 2, 1]], False),
        ([[1, 1, 0], [1, 1], [1, 2, 1]], False),
        ([[1, 1, 0], (1, 1, 1), [1, 2, 1]], False),  # JSON gives lists; a tuple is not one
        ([[1, 1, 0], [1, 1, 1], [1, 2, 1, 0]], False),
        ([[1, 1, 0], [1, 1, 1], "1 2 1"], False),
    ],
)
def test_path_poses_are_lists_of_three_integers(path, ok):
    r = record()
    r["path"] = path
    if ok:
        assert validate_record(r, "x.jsonl:1") is r
    else:
        with pytest.raises(RecordError, match=r"x.jsonl:1: field 'path' should be a non-empty list of \[row, col, heading\]"):
            validate_record(r, "x.jsonl:1")


def test_an_int_subclass_is_an_integer_in_a_pose():
    import enum

    class Heading(enum.IntEnum):
        EAST = 1

    r = record()
    r["path"] = [[1, 1, 0], [1, 1, Heading.EAST], [1, 2, Heading.EAST]]
    assert validate_record(r) is r


def test_missing_field():
    r = record()
    del r["seed"]
    with pytest.raises(RecordError, match="missing field.*seed"):
        validate_record(r)


def test_append_and_read_round_trip(tmp_path):
    path = tmp_path / "a" / "episodes.jsonl"
    for i in range(3):
        append_record(path, record(episode=i))
    back = read_records(path)
    assert [r["episode"] for r in back] == [0, 1, 2]
    assert back[1] == record(episode=1)


def test_read_errors_name_file_and_line(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text(dumps_record(record()) + "\n{not json\n")
    with pytest.raises(RecordError, match=r"episodes.jsonl:2: not valid JSON"):
        read_records(path)
    bad = record()
    bad["outcome"] = "none"
    path.write_text(dumps_record(record()) + "\n\n" + json.dumps(bad) + "\n")
    with pytest.raises(RecordError, match=r"episodes.jsonl:3: 'outcome'"):
        read_records(path)
    with pytest.raises(RecordError, match="no such episode log"):
        read_records(tmp_path / "missing.jsonl")


def test_partial_last_line_can_be_dropped(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text(dumps_record(record()) + "\n" + dumps_record(record(episode=1))[:20])
    with pytest.raises(RecordError):
        read_records(path)
    assert len(read_records(path, allow_partial_last=True)) == 1


def test_gzip_is_byte_identical_and_readable(tmp_path):
    recs = [record(episode=i) for i in range(4)]
    a, b = tmp_path / "a.jsonl.gz", tmp_path / "b.jsonl.gz"
    write_records(a, recs)
    write_records(b, recs)
    assert a.read_bytes() == b.read_bytes()
    assert gzip.decompress(a.read_bytes()).decode().count("\n") == 4
    assert read_records(a) == recs


def test_write_atomic_leaves_no_temporary(tmp_path):
    target = tmp_path / "summary.json"
    write_atomic(target, "{}")
    write_atomic(target, '{"a": 1}')
    assert target.read_text() == '{"a": 1}'
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_write_atomic_gives_a_plain_files_permissions_and_keeps_a_files_own(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        write_atomic(tmp_path / "new.md", "x")
        assert (tmp_path / "new.md").stat().st_mode & 0o777 == 0o644  # not mkstemp's 0600
        (tmp_path / "own.md").write_text("x")
        os.chmod(tmp_path / "own.md", 0o640)
        write_atomic(tmp_path / "own.md", "y")
        assert (tmp_path / "own.md").stat().st_mode & 0o777 == 0o640 and (tmp_path / "own.md").read_text() == "y"
    finally:
        os.umask(umask)


def test_write_or_remove_writes_atomically_or_removes_a_stale_file(tmp_path, monkeypatch):
    import os

    replaced = []

    def replace(src, dst):
        replaced.append((os.path.basename(src), os.path.basename(dst)))
        real_replace(src, dst)

    real_replace = os.replace
    monkeypatch.setattr(os, "replace", replace)
    target = tmp_path / "tables" / "seeds.md"
    assert write_or_remove(target, "# seeds\n") is True
    assert target.read_text() == "# seeds\n" and [p.name for p in target.parent.iterdir()] == ["seeds.md"]
    assert len(replaced) == 1 and replaced[0][1] == "seeds.md" and replaced[0][0].endswith(".tmp")  # via a temporary
    assert write_or_remove(target, None) is False and not target.exists()  # stale: its inputs are gone
    assert write_or_remove(target, None) is False and list(target.parent.iterdir()) == []  # nothing there: no error


def test_robots_and_privileged_are_optional_and_last():
    from benchmark.records import robots_of

    plain = record(reference=[[1, 1], [1, 2]])
    line = dumps_record(plain)
    assert '"robots"' not in line and '"privileged"' not in line and robots_of(plain, 3) == 3
    marked = dict(plain, privileged=True, robots=1, language="swap", shown="stop, then go ahead.")
    text = dumps_record(marked)
    # written after the other optional fields, in OPTIONAL_FIELDS order, so an ordinary record's bytes do not move
    assert text.startswith(line[:-1] + ',"language":"swap","shown":"stop, then go ahead.","robots":1,"privileged":true}')
    assert validate_record(json.loads(text)) and robots_of(marked, 3) == 1
    apart = dumps_record(dict(marked, isolation="in-process", fingerprint="sha256:00"))
    assert apart.endswith(',"privileged":true,"fingerprint":"sha256:00","isolation":"in-process"}')
    for key, value, want in (("robots", 0, "a positive integer"), ("robots", True, "a positive integer"),
                             ("privileged", False, "true"), ("privileged", 1, "true"),
                             ("isolation", "process", "'in-process'"), ("isolation", True, "'in-process'")):
        with pytest.raises(RecordError, match=f"field '{key}' should be {want}"):
            validate_record(dict(plain, **{key: value}), "x.jsonl:3")
