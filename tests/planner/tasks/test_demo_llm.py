"""``sheepdog demo --planner llm`` drives the twin through an OpenAI-compatible server; a model
that answers well is followed, one that fails falls back to the rules, never an exception."""

import json

import pytest

from sheepdog.cli import main


@pytest.mark.slow
def test_demo_with_llm_planner_follows_the_model_then_falls_back(fake_chat, tmp_path):
    fake_chat.decision(action="grasp", arm="right", reason="model: take the right tool")
    fake_chat.content("I think you should push")  # invalid: not the schema -> rules
    # Everything after that: the fake answers 503 -> fallback to the rules.
    out = tmp_path / "demo"
    code = main(
        [
            "demo", "--planner", "llm", "--llm-url", fake_chat.url, "--particles", "74",
            "--max-actions", "3", "--ground-truth", "--no-video", "--out", str(out),
        ]
    )  # fmt: skip
    assert code in (0, 1)
    trace = json.loads((out / "report.json").read_text())["action_trace"]
    assert trace[0]["action"] == "grasp" and trace[0]["arm"] == "right"
    assert trace[0]["source"] == "llm"
    assert all(a["source"] == "fallback" for a in trace[1:])
    assert len(fake_chat.requests) >= 3


def test_demo_llm_without_url_exits_two(tmp_path, monkeypatch):
    monkeypatch.delenv("SHEEPDOG_LLM_URL", raising=False)
    assert main(["demo", "--planner", "llm", "--out", str(tmp_path)]) == 2
