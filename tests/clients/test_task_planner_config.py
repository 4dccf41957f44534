"""The robot config's ``[task_planner]`` table: models by URL and name, never a key."""

from __future__ import annotations

import pytest

from clients.config import load_config
from clients.errors import ConfigError
from sheepdog.cli import main


def _with(example_path, tmp_path, table: str):
    path = tmp_path / "cell.toml"
    path.write_text(example_path.read_text().split("[task_planner]")[0] + table)
    return path


def test_task_planner_keys_are_read(example_path, tmp_path):
    cfg = load_config(_with(example_path, tmp_path, '[task_planner]\nplanner = "llm"\n'
                            'llm_url = "http://127.0.0.1:1/v1"\nvlm_model = "v"\n'
                            "step_deadline_s = 3.0\n"))  # fmt: skip
    tp = cfg.task_planner
    assert (tp.planner, tp.llm_url, tp.vlm_model, tp.step_deadline_s) == (
        "llm", "http://127.0.0.1:1/v1", "v", 3.0,
    )  # fmt: skip
    assert tp.options() == {"llm_url": "http://127.0.0.1:1/v1", "vlm_model": "v",
                            "step_deadline_s": 3.0}  # fmt: skip
    assert load_config(_with(example_path, tmp_path, "")).task_planner.planner == "rules"


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ('api_key = "sk-1"', "task_planner.api_key"),
        ('llm_url = "ftp://h"', "task_planner.llm_url"),
        ('planner = "gpt"', "task_planner.planner"),
        ("step_deadline_s = 0", "task_planner.step_deadline_s"),
        ('model = "x"', "task_planner.model"),
    ],
)
def test_bad_task_planner_keys_are_named(example_path, tmp_path, table, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(_with(example_path, tmp_path, f"[task_planner]\n{table}\n"))


def test_robot_check_validates_the_models(example_path, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("SHEEPDOG_LLM_URL", raising=False)
    cfg = str(_with(example_path, tmp_path, '[task_planner]\nplanner = "llm"\n'))
    assert main(["robot", "--config", cfg, "--check"]) == 2  # llm without a URL
    url = "http://127.0.0.1:1/v1"
    assert main(["robot", "--config", cfg, "--check", "--llm-url", url, "--vlm-url", url]) == 0
    assert "llm gpt-4o, vlm gpt-4o" in capsys.readouterr().out
