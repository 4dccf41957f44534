"""The LLM planner against a real-HTTP fake server: every reply ends in a valid decision."""

import json
import logging

import pytest

from planner.errors import InvalidInput
from planner.tasks.chat import LLMSettings
from planner.tasks.factory import TaskPlannerSettings, make_task_planner
from planner.tasks.llm import LLMPlanner
from planner.tasks.prompt import PROMPT_VERSION, build_messages
from planner.tasks.recorder import Recorder, RecorderSettings
from planner.tasks.rules import RulePlanner, RuleSettings
from planner.tasks.state import TaskState
from planner.tasks.validation import decision_violations

KEY = "sk-test-secret-0123456789"


def settings_for(fake, **kw):
    base = {"timeout_s": 1.0, "retries": 0, "retry_backoff_s": 0.0, "api_key": KEY}
    base.update(kw)
    return LLMSettings(base_url=fake.url, model="fake-model", **base)


@pytest.fixture
def far_group_held(cell):
    """Left arm holds its tool; the main group is far from the gate: the rules say herd."""
    return cell.graph([cell.group(60, (-0.2, 0.05), 0.3)], TaskState(holding=("left",)))


def test_valid_reply_is_used(fake_chat, far_group_held):
    fake_chat.decision(
        action="push", arm="left", group_index=0, trajectory_index=None, reason="model says push"
    )
    d = LLMPlanner(settings_for(fake_chat)).decide(far_group_held)
    assert (d.action, d.arm, d.group_index, d.source) == ("push", "left", 0, "llm")
    assert d.reason == "model says push"
    req = fake_chat.requests[0]
    assert req["path"] == "/v1/chat/completions"
    assert req["headers"]["Authorization"] == f"Bearer {KEY}"
    body = req["json"]
    assert body["model"] == "fake-model"
    assert body["messages"] == build_messages(far_group_held)
    assert "The left arm holds its T-tool." in body["messages"][-1]["content"]


def test_fenced_json_and_missing_arm_are_accepted(fake_chat, far_group_held):
    fake_chat.content('```json\n{"action": "herd", "group_index": 0}\n```')
    d = LLMPlanner(settings_for(fake_chat)).decide(far_group_held)
    assert (d.action, d.arm, d.source) == ("herd", "left", "llm")  # the only arm holding


def rule_decision(graph):
    return RulePlanner().decide(graph)


@pytest.mark.parametrize(
    "script",
    [
        lambda f: f.content("I think you should herd the candies."),  # not JSON
        lambda f: f.content('{"action": "teleport", "arm": "left"}'),  # unknown action
        lambda f: f.content('["herd"]'),  # JSON but not an object
        lambda f: f.content('{"action": "herd", "arm": "right"}'),  # unsafe: no tool held
        lambda f: f.content('{"action": "release", "arm": "left"}'),  # unsafe: particles left
        lambda f: f.content('{"action": "done"}'),  # unsafe: tools held, no clear check
        lambda f: f.content('{"action": "herd", "arm": "left", "group_index": 7}'),  # no group 7
        lambda f: f.content('{"action": "herd", "arm": "left", "group_index": -1}'),
        lambda f: f.oversized(),  # body larger than max_reply_bytes
        lambda f: f.content("{" + " " * 5000 + "}"),  # content larger than max_content_chars
        lambda f: f.raw(b"<html>not json</html>"),  # not a chat completion
        lambda f: f.raw(b'{"choices": []}'),
        lambda f: f.status(500),
        lambda f: f.status(429),
        lambda f: f.silent(),  # timeout
        lambda f: f.trickle(),  # a byte at a time: the overall deadline ends it
        lambda f: f.content("[" * 3000 + "]" * 3000),  # nesting deeper than json's recursion
        lambda f: f.content('{"action": "herd", "arm": "left", "group_index": NaN}'),
        lambda f: f.content('{"action": "herd", "arm": "left", "reason": 5}'),
    ],
    ids=[
        "prose",
        "unknown",
        "array",
        "herd-without-tool",
        "release-with-particles",
        "done-early",
        "group-out-of-range",
        "negative-index",
        "oversized-body",
        "oversized-content",
        "html",
        "no-choices",
        "http500",
        "http429",
        "silent",
        "trickle",
        "deep-nesting",
        "nan-index",
        "reason-not-text",
    ],
)
def test_bad_replies_fall_back_to_the_rules(fake_chat, far_group_held, script):
    script(fake_chat)
    planner = LLMPlanner(settings_for(fake_chat, timeout_s=0.3))
    d = planner.decide(far_group_held)
    expected = rule_decision(far_group_held)
    assert d.source == "fallback"
    assert (d.action, d.arm, d.group_index) == (expected.action, expected.arm, expected.group_index)
    assert "LLM failed" in d.reason
    assert decision_violations(d, far_group_held) == ()


def test_retry_recovers_after_a_bad_reply(fake_chat, far_group_held):
    fake_chat.content("not json")
    fake_chat.silent()
    fake_chat.decision(action="check")
    slept = []
    planner = LLMPlanner(
        settings_for(fake_chat, retries=2, timeout_s=0.3, retry_backoff_s=0.05),
        sleep=slept.append,
    )
    d = planner.decide(far_group_held)
    assert (d.action, d.source) == ("check", "llm")
    assert len(fake_chat.requests) == 3 and slept == [0.05, 0.05]


def test_unreachable_endpoint_falls_back(far_group_held):
    settings = LLMSettings(base_url="http://127.0.0.1:9/v1", timeout_s=0.5, retries=0)
    d = LLMPlanner(settings).decide(far_group_held)
    assert d.source == "fallback" and d.action == "herd"


def test_prompt_and_decision_logged_but_never_the_key(fake_chat, far_group_held, caplog):
    fake_chat.decision(action="herd", arm="left", group_index=0)
    fake_chat.content("garbage")
    planner = LLMPlanner(settings_for(fake_chat))
    with caplog.at_level(logging.DEBUG, logger="planner.tasks"):
        planner.decide(far_group_held)
        planner.decide(far_group_held)
    text = caplog.text
    assert PROMPT_VERSION in text and "group 0 (main)" in text
    assert "LLM decision" in text and "LLM fallback decision" in text
    assert KEY not in text
    assert KEY not in repr(planner.settings)


def test_record_then_replay_reproduces_decisions(fake_chat, cell, tmp_path):
    path = tmp_path / "responses.jsonl"
    graphs = [
        cell.graph([cell.group(60, (-0.2, 0.05), 0.3)]),
        cell.graph([cell.group(60, (-0.2, 0.05), 0.3)], TaskState(holding=("left",))),
        cell.graph([cell.group(60, (0.1, 0.0), 0.8)], TaskState(holding=("left",), steps=4)),
    ]
    fake_chat.decision(action="grasp", arm="left")
    fake_chat.content("nonsense")  # recorded, and the fallback is reproduced on replay
    fake_chat.silent()  # a recorded timeout
    recorded = make_task_planner(
        "llm",
        TaskPlannerSettings(
            llm=settings_for(fake_chat, timeout_s=0.3),
            recorder=RecorderSettings("record", str(path)),
        ),
    )
    first = [recorded.decide(g) for g in graphs]
    assert [d.source for d in first] == ["llm", "fallback", "fallback"]
    every = [json.loads(x) for x in path.read_text().splitlines()]
    lines = [x for x in every if "event" not in x]
    assert len(lines) == 3 and "error" in lines[2] and lines[0]["prompt_version"] == PROMPT_VERSION
    assert [x["kind"] for x in every if x.get("event") == "fallback"] == ["task", "task"]
    assert [x["seq"] for x in every] == list(range(1, 6))
    assert all(x["latency_s"] >= 0 and x["request"][-1]["role"] == "user" for x in lines)
    assert recorded.recorder.summary()["fallbacks"] == 2
    assert all(KEY not in x for x in path.read_text().splitlines())

    n_requests = len(fake_chat.requests)
    replayed = make_task_planner(
        "llm", TaskPlannerSettings(recorder=RecorderSettings("replay", str(path)))
    )
    again = [replayed.decide(g) for g in graphs]
    assert len(fake_chat.requests) == n_requests  # no model contacted
    assert [d.source for d in again] == ["llm", "fallback", "fallback"]
    assert replayed.recorder.summary()["fallbacks"] == 2
    for a, b in zip(first, again, strict=True):
        assert (a.action, a.arm, a.group_index, a.trajectory_index) == (
            b.action,
            b.arm,
            b.group_index,
            b.trajectory_index,
        )
    # a request never recorded: fallback, no exception
    extra = replayed.decide(cell.graph([cell.group(9, (0.0, -0.1), 0.5)]))
    assert extra.source == "fallback"


def test_bad_settings_and_replay_files(tmp_path):
    with pytest.raises(InvalidInput, match="base_url"):
        LLMSettings(base_url="ftp://example")
    with pytest.raises(InvalidInput, match="timeout_s"):
        LLMSettings(base_url="http://127.0.0.1:1/v1", timeout_s=0)
    with pytest.raises(InvalidInput, match="retries"):
        LLMSettings(base_url="http://127.0.0.1:1/v1", retries=-1)
    with pytest.raises(InvalidInput, match="needs a path"):
        RecorderSettings("record")
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"key": "abc"}\n')
    with pytest.raises(InvalidInput, match="neither"):
        Recorder(RecorderSettings("replay", str(bad)))
    with pytest.raises(InvalidInput, match="cannot read"):
        Recorder(RecorderSettings("replay", str(tmp_path / "missing.jsonl")))


def test_redirects_are_not_followed(fake_chat, far_group_held):
    """urllib would follow a 302 (as a GET, bearer token included): it is a failure here."""
    fake_chat.status(302)
    d = LLMPlanner(settings_for(fake_chat)).decide(far_group_held)
    assert d.source == "fallback" and len(fake_chat.requests) == 1


def test_a_dead_model_still_finishes_the_episode(fake_chat, cell):
    """Toy world (herd moves the pile 6 cm toward the gate, push empties the table); the
    server answers 503 to everything: every decision is the fallback, the loop ends done."""
    import numpy as np

    from planner.tasks.state import DONE, apply

    gate = np.array([0.2, 0.0])
    centre, coh, on_table = np.array([-0.2, -0.05]), 0.35, 80
    planner = LLMPlanner(settings_for(fake_chat))
    state, trace = TaskState(), []
    for _ in range(30):
        groups = [cell.group(on_table, centre, coh)] if on_table else []
        graph = cell.graph(groups, state)
        d = planner.decide(graph)
        assert d.source == "fallback" and decision_violations(d, graph) == ()
        trace.append(d.action)
        if d.action == DONE:
            break
        if d.action == "herd":
            centre = centre + 0.06 * (gate - centre) / np.linalg.norm(gate - centre)
            coh = min(0.9, coh + 0.1)
        if d.action == "push":
            on_table = 0
        state = apply(d.action, d.arm, graph.state, check_count=on_table)
    assert trace[0] == "grasp" and trace[-1] == DONE
    assert len(fake_chat.requests) == len(trace)


def test_settings_from_the_environment():
    env = {"SHEEPDOG_LLM_URL": "http://127.0.0.1:8080/v1", "OPENAI_API_KEY": KEY}
    s = LLMSettings.from_environ(env, timeout_s=2.0)
    assert (s.base_url, s.model, s.api_key, s.timeout_s) == (
        env["SHEEPDOG_LLM_URL"],
        "gpt-4o",
        KEY,
        2.0,
    )
    s = LLMSettings.from_environ({}, base_url="https://llm.example/v1", model="m")
    assert (s.api_key, s.model, s.endpoint) == ("", "m", "https://llm.example/v1/chat/completions")
    with pytest.raises(InvalidInput, match="SHEEPDOG_LLM_URL"):
        LLMSettings.from_environ({})


def test_few_shot_examples_agree_with_the_rules():
    """Each example's answer is what the rules decide for the example cell, and it is valid.

    The prompt teaches the paper's sequence (a check after every push, the main straggler
    first): the rules with their end-phase options off (``skip_checks_below``,
    ``sweep_stragglers``, ``push_small_below``; on by default for the rule planner)."""
    from planner.tasks.prompt import examples

    paper = RuleSettings(skip_checks_below=0.0, sweep_stragglers=False, push_small_below=0)
    pairs = examples()
    assert len(pairs) >= 4
    kinds = set()
    for graph, answer in pairs:
        d = RulePlanner(paper).decide(graph)
        assert (d.action, d.arm, d.group_index, d.trajectory_index) == (
            answer["action"],
            answer["arm"],
            answer["group_index"],
            answer["trajectory_index"],
        ), graph.state
        assert decision_violations(d, graph) == ()
        kinds.add(d.action)
    assert {"grasp", "herd", "check", "release"} <= kinds
