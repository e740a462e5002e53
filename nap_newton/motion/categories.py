"""Motion categories from clip descriptions, for reports by kind of motion (walk, run, turn, sit, ...).

CMU's descriptions are free text ("walk, veer left", "sit on high stool, stand up"); the development
collection's added_takes.csv (docs/data.md) tags its takes ("[category: walk_turn_veer]"). ``category`` takes
a tag when the description carries one and otherwise the first keyword rule that matches, in the order below
(so "run and turn" is a turn, "walk to sit" a sit).
The rules are deliberately few and printed in docs/motion_library.md.
"""

from __future__ import annotations

import re

CATEGORIES = ("sit", "turn", "run", "start/stop", "walk", "jump", "reach", "balance", "exercise", "climb",
              "gesture", "other")  # fmt: skip

RULES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("sit", ("sit", "stool", "chair")),
    ("turn", ("turn", "veer", "spin", "pivot")),
    ("run", ("run", "jog", "sprint")),
    ("start/stop", ("start", "stop")),
    ("walk", ("walk", "step", "stroll", "march")),
    ("jump", ("jump", "hop", "leap", "skip")),
    ("reach", ("reach", "grab", "pick up", "lift")),
    ("balance", ("balance",)),
    ("exercise", ("box", "punch", "kick", "jumping jack", "stretch", "exercise", "squat")),
    ("climb", ("climb", "hang", "swing", "playground")),
    ("gesture", ("wave", "gesture", "point", "clap", "talk", "conduct", "salute", "shrug", "signal", "drink",
                 "dance", "bow", "look")),
)  # fmt: skip

TAGS = {  # added_takes.csv's tags -> the categories above
    "walk": "walk", "walk_style": "walk", "walk_backward_sideways": "walk", "walk_turn_veer": "turn",
    "run_jog": "run", "run_turn_veer": "turn", "start_stop": "start/stop", "sit_stand": "sit", "reach": "reach",
    "gesture": "gesture", "jump_hop": "jump", "balance": "balance", "exercise_boxing": "exercise",
}  # fmt: skip

_TAG = re.compile(r"\[category:\s*([a-z_/]+)")


def category(description: str) -> str:
    """The category of a clip from its description (a tag first, then the keyword rules; "other" if none)."""
    tag = _TAG.search(description)
    if tag and tag.group(1) in TAGS:
        return TAGS[tag.group(1)]
    text = description.lower()
    for name, words in RULES:
        if any(re.search(rf"\b{re.escape(w)}", text) for w in words):
            return name
    return "other"


def added_take_descriptions(csv_path: str) -> dict[str, str]:
    """take ("05_01") -> its description with the category tag, from added_takes.csv."""
    import csv

    with open(csv_path, newline="") as f:
        return {row["take"]: row["description"] for row in csv.DictReader(f)}
