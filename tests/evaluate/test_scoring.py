"""What the evaluation says of imperfect traces: flagged traces and ratings, in plain sentences."""

from __future__ import annotations

from ferlctl.evaluate.scoring import contradiction_notes


def _feature(seed: int, flagged: list[int], action: str, labelled: list[int]) -> dict[str, object]:
    found = {"action": action, "flagged": flagged, "reasons": {str(t): ["starts high"] for t in flagged}}
    return {"seed": seed, "traces": 10, "contradictions": found, "labelled_traces": labelled}


def test_notes_name_the_flagged_traces_what_was_done_and_the_labels() -> None:
    document = {
        "features": [
            _feature(0, [7, 17], "drop", []),
            _feature(1, [], "warn", []),
            _feature(2, [18], "warn", [3]),
            {"seed": 3, "traces": 10, "contradictions": None, "labelled_traces": []},  # not checked
        ]
    }
    notes = contradiction_notes(document)
    assert notes[0] == (
        "seed 0 (10 traces): trace(s) 7, 17 contradict the others (7 starts high; 17 starts high); "
        "left out of training."
    )
    assert notes[1].startswith("seed 2 (10 traces): trace(s) 18")
    assert notes[1].endswith("kept as recorded.")
    assert notes[2].startswith("1 of 4 members were trained with start/end labels")
    assert len(notes) == 3
    assert contradiction_notes({"features": [_feature(0, [], "warn", [])]}) == []
