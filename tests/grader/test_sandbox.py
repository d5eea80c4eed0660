"""What the worker sends back is data, validated before it counts."""

import json

from grader.sandbox import _read_results


def test_forged_and_garbage_records_are_dropped(tmp_path):
    path = tmp_path / "results.jsonl"
    lines = [
        {"event": "loaded"},
        {"check": "test_real", "status": "passed", "detail": "", "hint": False},
        {"check": "test_invented_by_student", "status": "passed"},
        {"check": "test_real", "status": "full_marks_please"},
        {"check": "test_real", "status": "failed", "detail": "x" * 10_000, "hint": "yes"},
        [1, 2, 3],
    ]
    path.write_text("\n".join(json.dumps(x) for x in lines) + "\nnot json at all\n\x00\x01")
    outcome = _read_results(path, {"test_real"})
    assert outcome.loaded
    assert [r["status"] for r in outcome.records] == ["passed", "failed"]
    assert len(outcome.records[1]["detail"]) <= 600 and outcome.records[1]["hint"] is False


def test_missing_results_file_means_nothing_loaded(tmp_path):
    outcome = _read_results(tmp_path / "none.jsonl", {"a"})
    assert not outcome.loaded and outcome.records == []
