"""``POST /v1/plan`` with ``"planner": "llm"``: only the server's settings name the endpoint;
the model's valid answer (a non-default candidate) is followed, a failing model falls back to
the rules, and a server without an LLM answers 422."""

from __future__ import annotations

import json

import numpy as np


def _rules_answer(client, body):
    r = client.post("/v1/plan", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def test_llm_request_without_a_configured_llm_is_422(make_client, h):
    client = make_client(warm_up=False)
    r = client.post("/v1/plan", json=h.plan_body([-0.15, 0.05], n=60, planner="llm"))
    assert r.status_code == 422
    assert "not configured" in h.problem_of(r)["detail"]


def test_client_may_not_name_an_endpoint(make_client, h, fake_chat):
    client = make_client(warm_up=False, llm_url=fake_chat.url)
    for field in ("llm_url", "base_url", "api_key"):
        r = client.post(
            "/v1/plan", json=h.plan_body([-0.15, 0.05], n=60, planner="llm", **{field: "x"})
        )
        assert r.status_code == 422, field
    r = client.post("/v1/plan", json=h.plan_body([-0.15, 0.05], n=60, planner="gpt"))
    assert r.status_code == 422
    assert fake_chat.requests == []  # nothing reached the model


def test_llm_choice_of_candidate_is_followed(make_client, h, fake_chat):
    client = make_client(warm_up=False, llm_url=fake_chat.url, llm_model="test-model")
    body = h.plan_body([-0.15, 0.05], n=60, farthest_points=4)
    rules = _rules_answer(client, body)
    assert rules["decided_by"] == "rules" and rules["action"] == "herd"
    k = len(rules["candidates"])
    other = (rules["selected"] + 1) % k
    assert k >= 2 and other != rules["selected"]
    fake_chat.decision(action="herd", arm="left", group_index=0, trajectory_index=other)
    r = client.post("/v1/plan", json={**body, "planner": "llm"})
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["decided_by"] == "llm" and d["selected"] == other
    # the path followed starts behind the chosen candidate's first point (the stand-off)
    start = np.array(d["candidates"][other][0])
    assert np.linalg.norm(np.array(d["refined"]["states"][0][:2]) - start) < 0.03
    sent = fake_chat.requests[-1]["json"]
    assert sent["model"] == "test-model"
    prompt = sent["messages"][-1]["content"]
    assert f"Candidate trajectories (action tree) for group 0: {k}" in prompt
    assert "in the box" not in prompt.split("lies beyond it.")[1]


def test_failing_llm_falls_back_to_the_rules(make_client, h, fake_chat):
    client = make_client(warm_up=False, llm_url=fake_chat.url, llm_timeout_s=0.5)
    body = h.plan_body([-0.15, 0.05], n=60, farthest_points=4)
    rules = _rules_answer(client, body)
    fake_chat.status(500)
    fake_chat.content("push it, I think")  # the retry: not JSON
    r = client.post("/v1/plan", content=json.dumps({**body, "planner": "llm"}),
                    headers={"content-type": "application/json"})  # fmt: skip
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["decided_by"] == "fallback"
    assert (d["action"], d["selected"]) == (rules["action"], rules["selected"])


def test_vlm_picks_the_start_for_an_image_with_few_particles(make_client, h, fake_chat):
    r_px = 9.0
    centres = h.pile(15, r_px) + [250.05, 200]  # 15 particles: few (<= 20), the VLM is asked
    png = h.encode(h.disc_image(centres, r_px))
    H = [[0.001, 0.0, -0.4], [0.0, -0.001, 0.24], [0.0, 0.0, 1.0]]  # 1 mm / px
    form = {"gate": "[0.2, 0.0]", "walls": str(h.GATE_WALLS), "H_table_pixel": str(H)}
    files = {"image": ("s.png", png, "image/png")}
    plain = make_client(warm_up=False).post("/v1/plan", files=files, data=form)
    assert plain.status_code == 200, plain.text
    base = plain.json()
    k = len(base["candidates"])
    assert k >= 2
    other = (base["selected"] + 1) % k
    client = make_client(warm_up=False, vlm_url=fake_chat.url, vlm_model="vlm-test")
    fake_chat.decision(trajectory_index=other, reason="start there")
    r = client.post("/v1/plan", files=files, data=form)
    assert r.status_code == 200, r.text
    assert r.json()["selected"] == other and r.json()["decided_by"] == "rules"
    sent = fake_chat.requests[-1]["json"]
    assert sent["model"] == "vlm-test"
    parts = sent["messages"][-1]["content"]
    assert parts[1]["image_url"]["url"].startswith("data:image/png;base64,")
    # a VLM answer naming no candidate keeps the rules' choice
    fake_chat.content("somewhere left")
    fake_chat.content("{}")
    r = client.post("/v1/plan", files=files, data=form)
    assert r.status_code == 200 and r.json()["selected"] == base["selected"]
