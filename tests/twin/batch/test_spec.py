"""JobSpec validation (hostile input) and task expansion (stable ids, seeded particle counts)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.batch import InvalidJobSpec, JobSpec
from twin.batch.spec import expand


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"seeds": (3, 3)}, "0 <= a < b"),
        ({"seeds": (-1, 3)}, "0 <= a < b"),
        ({"seeds": (0,)}, "pair"),
        ({"seeds": "0:3"}, "pair"),
        ({"seeds": (0.5, 3)}, "integers"),
        ({"seeds": (True, 3)}, "integers"),
        ({"seeds": (0, 2), "strategies": ()}, "non-empty"),
        ({"seeds": (0, 2), "strategies": ("herd", "teleport")}, "unknown strategy 'teleport'"),
        ({"seeds": (0, 2), "strategies": ("herd", "herd")}, "repeat"),
        ({"seeds": (0, 2), "particles": (0, 5)}, "1 <= min"),
        ({"seeds": (0, 2), "particles": (10, 5)}, "1 <= min"),
        ({"seeds": (0, 2), "particles": (1, 10**9)}, "max <="),
        ({"seeds": (0, 2), "params": {"k": []}}, "1..1000"),
        ({"seeds": (0, 2), "params": {"k": 5}}, "list"),
        ({"seeds": (0, 2), "params": {"k": "abc"}}, "list"),
        ({"seeds": (0, 2), "params": {"k": [float("nan")]}}, "finite"),
        ({"seeds": (0, 2), "params": {"k": [[1, 2]]}}, "numbers, strings"),
        ({"seeds": (0, 2), "params": {"k": [1, 1]}}, "repeat"),
        ({"seeds": (0, 2), "params": {"bad key": [1]}}, "identifiers"),
        ({"seeds": (0, 2), "job_id": "../etc"}, "job_id"),
        ({"seeds": (0, 2), "job_id": ""}, "job_id"),
        ({"seeds": (0, 2), "idempotency_key": ""}, "idempotency_key"),
        ({"seeds": (0, 2), "task": "not a path"}, "dotted path"),
        ({"seeds": (0, 2), "entropy": -1}, "entropy"),
        ({"seeds": (0, 10**6), "strategies": ("herd", "direct")}, "at most"),
    ],
)
def test_bad_specs_raise_with_a_specific_message(kwargs, needle):
    with pytest.raises(InvalidJobSpec, match=None) as info:
        JobSpec(**kwargs)
    assert needle in str(info.value)
    assert isinstance(info.value, ValueError)


def test_from_dict_rejects_unknown_fields_and_round_trips():
    spec = JobSpec(seeds=(0, 4), strategies=("herd", "direct"), params={"k": [3, 5]})
    assert JobSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    with pytest.raises(InvalidJobSpec, match="unknown job fields"):
        JobSpec.from_dict({"seeds": [0, 2], "sedes": [1]})
    with pytest.raises(InvalidJobSpec, match="needs 'seeds'"):
        JobSpec.from_dict({})


def test_expansion_is_the_full_grid_with_unique_stable_ids():
    spec = JobSpec(
        seeds=(5, 9),
        strategies=("herd", "direct"),
        particles=(74, 140),
        params={"harmonics": [3, 5, 7], "k": [2, 5]},
    )
    tasks = expand(spec)
    assert len(tasks) == 4 * 2 * 3 * 2 == spec.total
    assert len({t.task_id for t in tasks}) == len(tasks)
    assert [t.ord for t in tasks] == list(range(len(tasks)))
    combos = {(t.seed, t.strategy, t.params["harmonics"], t.params["k"]) for t in tasks}
    assert len(combos) == len(tasks)
    assert [t.task_id for t in expand(spec)] == [t.task_id for t in tasks]


def test_particle_count_depends_on_the_seed_only():
    a = JobSpec(seeds=(0, 30), strategies=("herd",), particles=(74, 140))
    b = JobSpec(
        seeds=(10, 40), strategies=("direct", "herd"), particles=(74, 140), params={"k": [1, 2]}
    )
    counts_a = {t.seed: t.particles for t in expand(a)}
    for t in expand(b):
        if t.seed in counts_a:
            assert t.particles == counts_a[t.seed]
    # the draw is numpy's SeedSequence(entropy, spawn_key=(seed,)), computed here independently
    ss = np.random.SeedSequence(entropy=a.entropy, spawn_key=(7,))
    assert counts_a[7] == int(np.random.default_rng(ss).integers(74, 141))
    assert len(set(counts_a.values())) > 5  # really drawn, not constant


@settings(max_examples=40)
@given(lo=st.integers(1, 500), width=st.integers(0, 500), seed=st.integers(0, 2**40))
def test_particle_counts_stay_in_range(lo, width, seed):
    spec = JobSpec(seeds=(seed, seed + 1), particles=(lo, lo + width))
    assert lo <= spec.particle_count(seed) <= lo + width


def test_expansion_is_independent_of_pythonhashseed(tmp_path):
    code = (
        "import json; from twin.batch.spec import JobSpec, expand;"
        "s = JobSpec(seeds=(0, 6), strategies=('herd', 'direct'), params={'b': [1, 'x'],"
        " 'a': [0.5, True]});"
        "print(json.dumps([(t.task_id, t.particles, t.params) for t in expand(s)]))"
    )
    outs = []
    for hashseed in ("1", "4242"):
        env = dict(os.environ, PYTHONHASHSEED=hashseed)
        res = subprocess.run(
            [sys.executable, "-c", code],
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
            check=True,
        )
        outs.append(res.stdout)
    assert outs[0] == outs[1]


def test_from_request_accepts_the_http_body_and_refuses_server_side_fields():
    spec = JobSpec.from_request({"seeds": [0, 3], "strategies": ["herd"], "particles": [74, 80]})
    assert spec.seeds == (0, 3) and spec.task == "twin.rollout:run_episode"
    for bad in ({"seeds": [0, 3], "task": "os:system"}, {"seeds": [0, 3], "entropy": 1}):
        with pytest.raises(InvalidJobSpec, match="unknown job fields"):
            JobSpec.from_request(bad)
    with pytest.raises(InvalidJobSpec, match="JSON object"):
        JobSpec.from_request([0, 3])
