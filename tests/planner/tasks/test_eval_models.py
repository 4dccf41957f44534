"""``sheepdog eval`` with an LLM: the flags reach every rollout, the report rows carry the
planner's figures, every exchange lands in FILE.exchanges.jsonl and ``--replay`` re-runs the
rollouts offline with the same action traces."""

from __future__ import annotations

import json

import pytest

from sheepdog.cli import main

pytestmark = pytest.mark.slow


def _answer(request):
    last = request["messages"][-1]["content"]
    if "holds its T-tool" not in last:
        return "content", json.dumps({"action": "grasp", "arm": "left"})
    return "content", json.dumps({"action": "herd", "arm": "left", "group_index": 0})


def _trace(path):
    ep = json.loads(path.read_text())["episodes"][0]
    return ep, [{k: v for k, v in a.items() if k != "mpc_solve_s"} for a in ep["action_trace"]]


def test_eval_records_and_replays(fake_chat, tmp_path):
    fake_chat.responder = _answer
    common = ["eval", "--seeds", "1:2", "--particles", "74:74", "--workers", "1", "--no-progress",
              "--param", "layout=near_wall", "--param", "max_actions=3",
              "--param", "mode=kinematic"]  # fmt: skip
    out = tmp_path / "e.json"
    code = main([*common, "--planner", "llm", "--llm-url", fake_chat.url, "--llm-model", "m-2",
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    ep, trace = _trace(out)
    assert (ep["planner"], ep["model"], ep["fallbacks"]) == ("llm", "m-2", 0)
    assert ep["model_requests"] == len(fake_chat.requests) >= 3
    assert [a["source"] for a in trace] == ["llm"] * len(trace)
    recording = tmp_path / "e.exchanges.jsonl"
    assert recording.is_file()
    n = len(fake_chat.requests)
    again = tmp_path / "again.json"
    assert main([*common, "--replay", str(recording), "--out", str(again)]) == 0
    assert len(fake_chat.requests) == n  # offline
    ep2, trace2 = _trace(again)
    assert trace2 == trace and ep2["recorder"] == "replay" and ep2["model"] == "m-2"


def test_eval_model_flags_are_validated_before_any_rollout(tmp_path, monkeypatch):
    monkeypatch.delenv("SHEEPDOG_LLM_URL", raising=False)
    base = ["eval", "--seeds", "0:1", "--out", str(tmp_path / "x.json")]
    assert main([*base, "--planner", "llm"]) == 2  # no URL anywhere
    assert main([*base, "--vlm-url", "ftp://x"]) == 2
    assert main([*base, "--planner", "llm", "--llm-url", "http://h/v1", "--param",
                 "llm_url=http://g/v1"]) == 2  # fmt: skip
