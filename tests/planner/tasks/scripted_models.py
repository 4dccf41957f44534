"""Scripted stand-ins for an LLM and a VLM, answering from the prompt text alone.

They read only what a model reads (the grounding text, the VLM prompt), so an episode
driven by them depends on nothing but the prompts. The LLM follows the paper's sequence
and names the candidate after the rule's choice, ``(rule + 1) % k``; the VLM answers the
start point of the last candidate and ``remaining: 0`` (the image count stands).
"""

from __future__ import annotations

import json
import re

_GROUP = re.compile(r"^- group (\d+)(?: \(main\))?: (\d+) particles, .*?, ([0-9.]+) m from the gate")
_CANDS = re.compile(r"^Candidate trajectories \(action tree\) for group (\d+): (\d+);")
_RULE = re.compile(r"^- trajectory (\d+) \(the rule's choice")
_SEEN = re.compile(r"^Particles seen on the table by the camera: (\d+)\.")
_TASK = re.compile(r"^Task so far: .*?last action (\w+),")
_PICK = re.compile(r"^- trajectory (\d+): starts at \(([-+0-9.]+), ([-+0-9.]+)\)")


def llm_answer(grounding: str) -> dict[str, object]:
    """The scripted LLM's decision for a grounding text."""
    lines = grounding.splitlines()
    holding = [a for a in ("left", "right") if f"The {a} arm holds its T-tool." in lines]
    groups = [(int(m[1]), int(m[2]), float(m[3])) for m in map(_GROUP.match, lines) if m]
    cands = next((m for m in map(_CANDS.match, lines) if m), None)
    rule = next((int(m[1]) for m in map(_RULE.match, lines) if m), None)
    seen = next(int(m[1]) for m in map(_SEEN.match, lines) if m)
    last = next(m[1] for m in map(_TASK.match, lines) if m)
    unchecked = "no check since the last herd/push" in grounding or "no check yet" in grounding
    if "the last check counted 0 particles" in grounding:
        if holding:
            return {"action": "release", "arm": holding[0], "reason": "table clear"}
        return {"action": "done", "reason": "finished"}
    if not holding:
        if not groups:
            return {"action": "check", "reason": "nothing seen"}
        return {"action": "grasp", "arm": "left", "reason": "take a tool"}
    if unchecked and (last == "push" or (seen <= 10 and last in ("herd", "push"))):
        return {"action": "check", "reason": "verify"}
    if not groups:
        return {"action": "check", "reason": "re-observe"}
    _, _, distance = groups[0]
    index = None
    if cands is not None and int(cands[1]) == 0 and rule is not None and int(cands[2]) >= 2:
        index = (rule + 1) % int(cands[2])
    return {
        "action": "push" if distance <= 0.15 else "herd",
        "arm": holding[0],
        "group_index": 0,
        "trajectory_index": index,
        "reason": "scripted",
    }


def vlm_answer(text: str) -> dict[str, object]:
    """The scripted VLM's answer to a count or a start-choice prompt."""
    if "Count the particles" in text:
        return {"remaining": 0, "reason": "scripted"}
    starts = [(int(m[1]), float(m[2]), float(m[3])) for m in map(_PICK.match, text.splitlines()) if m]
    _, x, y = starts[-1]
    return {"start": [x, y], "reason": "scripted: the last candidate"}


def responder(request: dict) -> tuple[str, object]:
    """The fake server's reply to one chat-completions request."""
    last = request["messages"][-1]["content"]
    if isinstance(last, list):  # a VLM request: text + image
        text = next(p["text"] for p in last if p.get("type") == "text")
        return "content", json.dumps(vlm_answer(text))
    return "content", json.dumps(llm_answer(last))
