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
            "demo", "--mode", "kinematic", "--planner", "llm", "--llm-url", fake_chat.url,
            "--particles", "74",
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


def _scripted(request):
    """A model that always answers the rules' next step for the few-shot-free prompt: grasp,
    then herd group 0 along candidate 0, then check (enough for a 3-action episode)."""
    last = request["messages"][-1]["content"]
    if isinstance(last, list):
        return "content", json.dumps({"trajectory_index": 0, "reason": "first"})
    if "holds its T-tool" not in last:
        return "content", json.dumps({"action": "grasp", "arm": "left"})
    if "Candidate trajectories" in last:
        return "content", json.dumps(
            {"action": "herd", "arm": "left", "group_index": 0, "trajectory_index": 0}
        )
    return "content", json.dumps({"action": "check"})


@pytest.mark.slow
def test_demo_records_every_exchange_and_replays_offline(fake_chat, tmp_path):
    fake_chat.responder = _scripted
    out = tmp_path / "rec"
    args = ["demo", "--mode", "kinematic", "--particles", "74", "--layout", "near_wall",
            "--seed", "1",
            "--max-actions", "3", "--no-video"]  # fmt: skip
    code = main([*args, "--planner", "llm", "--llm-url", fake_chat.url, "--llm-model", "m-1",
                 "--vlm-url", fake_chat.url, "--out", str(out)])  # fmt: skip
    assert code in (0, 1)
    report = json.loads((out / "report.json").read_text())
    lines = [json.loads(x) for x in (out / "exchanges.jsonl").read_text().splitlines()]
    assert lines[0]["event"] == "session" and lines[0]["model"] == "m-1"
    assert (
        sum(1 for x in lines if "key" in x) == len(fake_chat.requests) == report["model_requests"]
    )
    assert report["model"] == "m-1" and report["planner"] == "llm"
    n = len(fake_chat.requests)
    again = tmp_path / "replay"
    code = main([*args, "--replay", str(out / "exchanges.jsonl"), "--out", str(again)])
    assert code in (0, 1) and len(fake_chat.requests) == n  # offline
    replayed = json.loads((again / "report.json").read_text())
    strip = [{k: v for k, v in a.items() if k != "mpc_solve_s"} for a in report["action_trace"]]
    assert [
        {k: v for k, v in a.items() if k != "mpc_solve_s"} for a in replayed["action_trace"]
    ] == strip
    assert replayed["recorder"] == "replay" and replayed["model"] == "m-1"


def test_demo_refuses_a_missing_replay_file_and_keys_on_the_command_line(tmp_path):
    assert main(["demo", "--replay", str(tmp_path / "none.jsonl"), "--out", str(tmp_path)]) == 2
    # there is no flag for a key (the environment only): argparse refuses it
    assert main(["demo", "--planner", "llm", "--llm-api-key", "sk-x", "--out", str(tmp_path)]) == 2
