"""The per-step deadline, the options -> settings mapping, the VLM start choice and the
recorder's report figures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner.errors import InvalidInput
from planner.tasks.base import Decision
from planner.tasks.candidates import CandidateSet, candidate_set
from planner.tasks.chat import LLMSettings
from planner.tasks.deadline import StepDeadline
from planner.tasks.exchange import ask_validated
from planner.tasks.factory import TaskPlannerSettings, make_task_session
from planner.tasks.options import split_task_options, task_settings_from
from planner.tasks.recorder import Recorder, RecorderSettings

KEY = "sk-test-secret-key"


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_step_deadline_counts_down_and_restarts():
    clock = Clock()
    d = StepDeadline(2.0, clock=clock)
    assert d.remaining() == float("inf")  # not started: no limit yet
    d.start()
    clock.t += 1.5
    assert d.remaining() == pytest.approx(0.5) and not d.expired
    clock.t += 0.5
    assert d.remaining() == 0.0 and d.expired
    d.start()
    assert d.remaining() == pytest.approx(2.0)
    assert StepDeadline(None).remaining() == float("inf")
    for bad in (0, -1, float("nan"), 601):
        with pytest.raises(InvalidInput):
            StepDeadline(bad)


def test_expired_deadline_starts_no_request_and_is_recorded(fake_chat, tmp_path):
    clock = Clock()
    deadline = StepDeadline(1.0, clock=clock)
    deadline.start()
    clock.t += 5.0
    path = tmp_path / "x.jsonl"
    rec = Recorder(RecorderSettings("record", str(path)))
    settings = LLMSettings(base_url=fake_chat.url, retries=2, retry_backoff_s=0.0)
    fake_chat.decision(action="check")
    value, failure = ask_validated(
        settings, rec, [{"role": "user", "content": "hi"}], str, kind="task",
        prompt_version="v", sleep=lambda s: None, deadline=deadline,
    )  # fmt: skip
    assert value is None and "deadline" in str(failure)
    assert fake_chat.requests == []
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert len(lines) == 3 and all("deadline" in x["error"] for x in lines)
    # a replay of that file repeats the failure without a deadline or a server
    replay = Recorder(RecorderSettings("replay", str(path)))
    value, failure = ask_validated(
        settings, replay, [{"role": "user", "content": "hi"}], str, kind="task",
        prompt_version="v", sleep=lambda s: None,
    )  # fmt: skip
    assert value is None and "deadline" in str(failure)


def test_request_timeout_is_cut_to_the_time_left(fake_chat):
    """A silent server with a 30 s request timeout: the step's 0.4 s budget ends the wait
    (the reply would never come; only the deadline can end it before the test's 20 s)."""
    deadline = StepDeadline(0.4)
    deadline.start()
    fake_chat.silent()
    settings = LLMSettings(base_url=fake_chat.url, timeout_s=30.0, retries=3)
    rec = Recorder()
    value, failure = ask_validated(
        settings, rec, [{"role": "user", "content": "hi"}], str, kind="task",
        prompt_version="v", sleep=lambda s: None, deadline=deadline,
    )  # fmt: skip
    assert value is None
    assert len(fake_chat.requests) == 1  # the retries did not start: the step ran out
    assert rec.summary()["failures"] == 4


def test_options_build_settings_with_keys_from_the_environment_only(tmp_path):
    env = {"SHEEPDOG_LLM_API_KEY": KEY, "SHEEPDOG_VLM_URL": "http://127.0.0.1:2/v1"}
    s = task_settings_from(
        "llm",
        {"llm_url": "http://127.0.0.1:1/v1", "llm_model": "m1", "vlm_model": "v1",
         "vlm_pick_below": 50, "step_deadline_s": 3.0, "record": str(tmp_path / "r.jsonl")},
        env,
    )  # fmt: skip
    assert (s.llm.base_url, s.llm.model, s.llm.api_key) == ("http://127.0.0.1:1/v1", "m1", KEY)
    assert (s.vlm.base_url, s.vlm.model, s.vlm.api_key) == ("http://127.0.0.1:2/v1", "v1", KEY)
    assert (s.vision.vlm_pick_below, s.step_deadline_s, s.recorder.mode) == (50, 3.0, "record")
    assert KEY not in repr(s)
    rules = task_settings_from("rules", {}, {})
    assert rules.llm is None and rules.vlm is None
    for planner, options, match in (
        ("llm", {}, "SHEEPDOG_LLM_URL"),
        ("llm", {"llm_url": "http://h/v1", "api_key": KEY}, "environment"),
        ("rules", {"vlm_url": "ftp://h"}, "http"),
        ("rules", {"record": "a", "replay": "b"}, "exclude"),
        ("rules", {"llm_urll": "x"}, "unknown"),
        ("rules", {"step_deadline_s": 0}, "step_deadline_s"),
        ("gpt", {}, "planner"),
    ):
        with pytest.raises(InvalidInput, match=match):
            task_settings_from(planner, options, {})
    task, rest = split_task_options({"llm_url": "u", "layout": "x", "api_key": "k"})
    assert task == {"llm_url": "u", "api_key": "k"} and rest == {"layout": "x"}


def _far_group(cell):
    from planner.scene import scene_from_particles

    rng = np.random.default_rng(3)
    pts = rng.normal(scale=0.02, size=(30, 2)) + [-0.2, 0.05]
    return scene_from_particles(pts, 0.0065)


def test_vlm_start_choice_replaces_the_index_when_few_remain(fake_chat, cell, workspace):
    scene = _far_group(cell)
    cands = candidate_set(scene.groups[0], workspace, group_index=0)
    k = len(cands)
    assert k >= 2
    other = (cands.rule_choice + 1) % k
    settings = TaskPlannerSettings(vlm=LLMSettings(base_url=fake_chat.url, retries=0))
    session = make_task_session("rules", settings, workspace=workspace)
    image = np.zeros((48, 64, 3), np.uint8)
    herd = Decision("herd", "left", group_index=0)
    start = cands.starts[other]
    fake_chat.content(json.dumps({"start": [float(start[0]), float(start[1])], "reason": "x"}))
    d = session.choose_start(herd, cands, image, particles_seen=5)
    assert (d.trajectory_index, d.trajectory_source, d.source) == (other, "vlm", "rules")
    # many particles: no VLM question, the rule's choice
    n = len(fake_chat.requests)
    d = session.choose_start(herd, cands, image, particles_seen=500)
    assert (d.trajectory_index, d.trajectory_source) == (cands.rule_choice, "rules")
    assert len(fake_chat.requests) == n
    # an answer out of range is refused: the decision keeps its index, one fallback counted
    fake_chat.content(json.dumps({"trajectory_index": k + 3}))
    d = session.choose_start(herd, cands, image, particles_seen=5)
    assert d.trajectory_index == cands.rule_choice
    assert session.report()["fallbacks_by_kind"] == {"vlm-pick": 1}
    # a check, or another group's motion, is untouched
    assert session.choose_start(Decision("check"), cands, image, 5) == Decision("check")
    other_group = Decision("herd", "left", group_index=1)
    assert session.choose_start(other_group, cands, image, 5) is other_group


def test_report_latency_percentiles(tmp_path):
    rec = Recorder()
    for i in range(1, 21):  # latencies 1..20 s
        rec.record("k", kind="task", model="m", prompt_version="v", content="x", latency_s=i)
    rec.note_fallback("task", "why")
    s = rec.summary()
    # linear-interpolated percentiles of 1..20: p50 = 10.5, p95 = 1 + 0.95 * 19 = 19.05
    assert (s["requests"], s["fallbacks"], s["latency_p50_s"], s["latency_p95_s"]) == (
        20, 1, 10.5, 19.05,
    )  # fmt: skip
    assert Recorder().summary()["latency_p50_s"] is None


def test_candidate_set_validation(workspace):
    with pytest.raises(InvalidInput):
        CandidateSet(0, (), 0)
    with pytest.raises(InvalidInput):
        CandidateSet(0, (np.array([[0, 0], [0.2, 0]]),), 1)
    with pytest.raises(InvalidInput):
        CandidateSet(-1, (np.array([[0, 0], [0.2, 0]]),), 0)
