"""End-to-end episodes with models on a local OpenAI-compatible test server (127.0.0.1).

Small, fast episodes (74 particles, kinematic, a blob pressed against a gate wall). The models
are scripted: they read only the prompt text (as a model would) and answer by a fixed rule,
so the test knows, independently of the loop, which candidate each answer names:

* valid answers, the LLM naming the candidate after the rule's choice and the VLM the last
  candidate's start: the episode executes those choices (``action_trace`` ``selected`` and
  ``selected_by``) and delivers every particle; the exchanges are recorded;
* the recording replayed offline (no server): the same action trace;
* the same episode with the simulator's true counts and positions perturbed (+1000 particles,
  +5 m): byte-identical prompts, so no prompt holds state the camera could not see;
* garbage, HTTP 500 and timeouts: every particle still delivered, through the fallbacks,
  which the report counts.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace

import pytest

from planner.tasks.options import task_settings_from

pytestmark = pytest.mark.slow

EPISODE = {
    "seed": 1,
    "particles": 74,
    "layout": "near_wall",
    "mode": "kinematic",
    "max_actions": 60,
}
VLM_PICK_BELOW = 40  # the VLM chooses the start once 40 or fewer particles are seen

_GROUP = re.compile(
    r"^- group (\d+)(?: \(main\))?: (\d+) particles, .*?, ([0-9.]+) m from the gate"
)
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
    starts = [
        (int(m[1]), float(m[2]), float(m[3])) for m in map(_PICK.match, text.splitlines()) if m
    ]
    _, x, y = starts[-1]
    return {"start": [x, y], "reason": "scripted: the last candidate"}


def responder(request: dict) -> tuple[str, object]:
    """The fake server's reply to one chat-completions request."""
    last = request["messages"][-1]["content"]
    if isinstance(last, list):  # a VLM request: text + image
        text = next(p["text"] for p in last if p.get("type") == "text")
        return "content", json.dumps(vlm_answer(text))
    return "content", json.dumps(llm_answer(last))


def _run(settings, planner="llm"):
    from twin.episode import EpisodeConfig
    from twin.rollout import EpisodeRunner

    return EpisodeRunner(EpisodeConfig(**EPISODE, planner=planner, task_settings=settings)).run()


def _strokes(row):
    return [a for a in row["action_trace"] if a["action"] in ("herd", "push")]


def _without_timings(trace):
    return [{k: v for k, v in a.items() if k != "mpc_solve_s"} for a in trace]


def _texts(requests):
    out = []
    for r in requests:
        content = r["json"]["messages"][-1]["content"]
        out.append(content if isinstance(content, str) else content[0]["text"])
    return out


@pytest.fixture(scope="module")
def recorded(fake_chat_module, tmp_path_factory):
    """One episode with valid scripted models, recorded to JSONL."""
    fake = fake_chat_module
    fake.responder = responder
    path = tmp_path_factory.mktemp("models") / "exchanges.jsonl"
    options = {
        "llm_url": fake.url,
        "llm_model": "scripted-llm",
        "vlm_url": fake.url,
        "vlm_model": "scripted-vlm",
        "vlm_pick_below": VLM_PICK_BELOW,
        "record": str(path),
    }
    settings = task_settings_from("llm", options, {})  # fmt: skip
    n0 = len(fake.requests)
    result = _run(settings)
    return {"result": result, "path": path, "requests": list(fake.requests[n0:])}


def test_valid_answers_are_executed_and_deliver_everything(recorded):
    from planner.tasks.prompt import PROMPT_VERSION

    row = recorded["result"].row
    assert row["particles_in_box"] == row["particles_total"] == 74
    assert row["stop_reason"] == "done"
    strokes = _strokes(row)
    by_llm = [a for a in strokes if a["selected_by"] == "llm"]
    by_vlm = [a for a in strokes if a["selected_by"] == "vlm"]
    assert by_llm and by_vlm, [a["selected_by"] for a in strokes]
    for a in by_llm:  # the scripted LLM names the candidate after the rule's choice
        assert a["selected"] == (a["rule_choice"] + 1) % a["candidates"]
        assert a["candidates"] >= 2
    assert any(a["selected"] != a["rule_choice"] for a in by_llm)  # a non-default index ran
    for a in by_vlm:  # the scripted VLM names the last candidate's start
        assert a["selected"] == a["candidates"] - 1
    assert all(a["source"] in ("llm", "rollout") for a in row["action_trace"])
    assert (row["model"], row["vlm_model"], row["prompt_version"]) == (
        "scripted-llm", "scripted-vlm", PROMPT_VERSION,
    )  # fmt: skip
    assert row["fallbacks"] == 0
    assert row["model_latency_p50_s"] is not None and row["model_latency_p95_s"] is not None
    lines = [json.loads(x) for x in recorded["path"].read_text().splitlines()]
    exchanges = [x for x in lines if "key" in x]
    assert len(exchanges) == len(recorded["requests"]) == row["model_requests"]
    assert lines[0]["event"] == "session" and lines[0]["model"] == "scripted-llm"
    assert {x["kind"] for x in exchanges} >= {"task", "vlm-pick"}


def test_replay_reproduces_the_action_trace_offline(recorded, fake_chat_module):
    n = len(fake_chat_module.requests)
    settings = task_settings_from(
        "rules", {"replay": str(recorded["path"]), "vlm_pick_below": VLM_PICK_BELOW}, {}
    )
    again = _run(settings, planner="rules")  # the recording turns the LLM and the VLM on
    assert len(fake_chat_module.requests) == n  # no model contacted
    first = recorded["result"].row
    assert _without_timings(again.row["action_trace"]) == _without_timings(first["action_trace"])
    assert again.row["fallbacks"] == 0 and again.row["planner"] == "llm"


_BOX_COUNT = re.compile(r"\d+\s+(?:particles\s+)?(?:are\s+)?in the box")


def test_prompts_hold_only_what_the_camera_saw(recorded, fake_chat_module, monkeypatch):
    """Perturbing every simulator-only value (true counts, true positions, the total) leaves
    every prompt byte-identical; and no prompt states an in-box count."""
    import twin.rollout

    real = twin.rollout.TwinExecutor

    class Perturbed(real):  # type: ignore[misc, valid-type]
        def observe(self):
            obs = super().observe()
            centres = None if obs.true_centres is None else obs.true_centres + 5.0
            return replace(
                obs,
                on_table=None if obs.on_table is None else obs.on_table + 1000,
                in_box=None if obs.in_box is None else obs.in_box + 1000,
                true_centres=centres,
                particles_total=None if obs.particles_total is None else obs.particles_total + 1000,
            )

    monkeypatch.setattr(twin.rollout, "TwinExecutor", Perturbed)
    fake = fake_chat_module
    fake.responder = responder
    options = {
        "llm_url": fake.url,
        "llm_model": "scripted-llm",
        "vlm_url": fake.url,
        "vlm_model": "scripted-vlm",
        "vlm_pick_below": VLM_PICK_BELOW,
    }
    n0 = len(fake.requests)
    perturbed = _run(task_settings_from("llm", options, {}))  # fmt: skip
    prompts = _texts(fake.requests[n0:])
    assert prompts == _texts(recorded["requests"])
    seen = [o.seen for o in recorded["result"].observations]
    for text in prompts:
        assert not _BOX_COUNT.search(text), text
        m = re.search(r"Particles seen on the table by the camera: (\d+)\.", text)
        if m:
            assert int(m[1]) in seen
    assert perturbed.row["action_trace"][0]["on_table_before"] != 0


def test_failing_models_fall_back_and_still_deliver_everything(fake_chat):
    script = ["garbage", "status", "silent"]
    calls = {"n": 0}

    def failing(request):
        kind = script[calls["n"] % len(script)]
        calls["n"] += 1
        if kind == "status":
            return "status", 500
        if kind == "silent":
            return "silent", None
        return "content", "I would push the candies, probably."

    fake_chat.responder = failing
    options = {
        "llm_url": fake_chat.url,
        "vlm_url": fake_chat.url,
        "llm_timeout_s": 0.3,
        "vlm_timeout_s": 0.3,
        "step_deadline_s": 1.0,
        "vlm_pick_below": VLM_PICK_BELOW,
    }
    result = _run(task_settings_from("llm", options, {}))  # fmt: skip
    row = result.row
    assert row["particles_in_box"] == row["particles_total"] == 74
    decisions = len(result.observations)  # one decision per observation, the last is "done"
    assert row["stop_reason"] == "done"
    assert row["fallbacks_by_kind"]["task"] == decisions
    assert row["fallbacks_by_kind"].get("vlm-pick", 0) >= 1
    assert row["fallbacks"] == sum(row["fallbacks_by_kind"].values())
    assert all(a["source"] != "llm" for a in row["action_trace"])
    assert all(a.get("selected_by") != "vlm" for a in _strokes(row))
    assert calls["n"] >= decisions
