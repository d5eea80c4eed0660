"""What the judge sends back is data, validated before it counts."""

import json

from grader.judging.protocol import parse_records


def test_forged_and_garbage_records_are_dropped():
    lines = [
        {"event": "loaded"},
        {"check": "test_real", "status": "passed", "detail": "", "hint": False},
        {"check": "test_invented_by_student", "status": "passed"},
        {"check": "test_real", "status": "full_marks_please"},
        {"check": "test_real", "status": "failed", "detail": "x" * 10_000, "hint": "yes"},
        [1, 2, 3],
    ]
    raw = ("\n".join(json.dumps(x) for x in lines) + "\nnot json at all\n\x00\x01").encode()
    event, records = parse_records(raw, {"test_real"})
    assert event == {"event": "loaded", "detail": ""}
    assert [r["status"] for r in records] == ["passed", "failed"]
    assert len(records[1]["detail"]) <= 600 and records[1]["hint"] is False


def test_no_output_means_nothing_loaded():
    assert parse_records(b"", {"a"}) == (None, [])
