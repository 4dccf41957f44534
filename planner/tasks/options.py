"""Task-planner settings from flat options (CLI flags, eval params, robot config, service).

One mapping of plain values -> :class:`TaskPlannerSettings`, so ``demo``, ``eval`` (its
``--param`` values reach the rollout as params), ``robot`` (its ``[task_planner]`` keys)
and ``serve`` configure the LLM and the VLM the same way. Endpoints and models come from
the options or the environment (``SHEEPDOG_LLM_URL`` / ``_MODEL``, ``SHEEPDOG_VLM_URL`` /
``_MODEL``); API keys only from the environment (``SHEEPDOG_LLM_API_KEY``,
``SHEEPDOG_VLM_API_KEY``, ``OPENAI_API_KEY``), never from an option.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from planner.errors import InvalidInput, PlannerError
from planner.tasks.chat import LLMSettings
from planner.tasks.factory import KINDS, TaskPlannerSettings
from planner.tasks.recorder import RecorderSettings

TASK_OPTIONS: tuple[str, ...] = (
    "llm_url",
    "llm_model",
    "llm_timeout_s",
    "llm_retries",
    "vlm_url",
    "vlm_model",
    "vlm_timeout_s",
    "vlm_below",
    "vlm_pick_below",
    "step_deadline_s",
    "record",
    "replay",
)
"""The option names (also the eval ``--param`` names and robot-config keys)."""

_SECRETS = ("api_key", "llm_api_key", "vlm_api_key", "key")


def _number(options: Mapping[str, Any], name: str) -> float | None:
    v = options.get(name)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise InvalidInput(f"{name} must be a number, got {v!r}")
    return float(v)


def _integer(options: Mapping[str, Any], name: str) -> int | None:
    v = options.get(name)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int):
        raise InvalidInput(f"{name} must be an integer, got {v!r}")
    return v


def _text(options: Mapping[str, Any], name: str) -> str | None:
    v = options.get(name)
    if v is None or v == "":
        return None
    if not isinstance(v, str):
        raise InvalidInput(f"{name} must be a string, got {v!r}")
    return v


def task_settings_from(
    planner: str,
    options: Mapping[str, Any],
    environ: Mapping[str, str],
    base: TaskPlannerSettings | None = None,
) -> TaskPlannerSettings:
    """Task-planner settings for ``planner`` (``"rules"`` or ``"llm"``) from ``options``.

    The LLM is configured for ``planner="llm"`` (its URL from ``llm_url`` or
    ``SHEEPDOG_LLM_URL``; not needed with ``replay``); the VLM whenever ``vlm_url`` or
    ``SHEEPDOG_VLM_URL`` is set. ``record`` / ``replay`` name the JSONL file of the exchanges.

    Raises:
        InvalidInput: an unknown planner or option, a key passed as an option, both record
            and replay, ``llm`` without a URL, or a value the settings refuse.
    """
    if planner not in KINDS:
        raise InvalidInput(f"planner must be one of {KINDS}, got {planner!r}")
    secret = sorted(k for k in options if k in _SECRETS)
    if secret:
        raise InvalidInput(
            f"{secret[0]} may not be passed as an option: set SHEEPDOG_LLM_API_KEY / "
            "SHEEPDOG_VLM_API_KEY in the environment"
        )
    unknown = sorted(set(options) - set(TASK_OPTIONS))
    if unknown:
        raise InvalidInput(f"unknown task-planner options {unknown}; valid: {list(TASK_OPTIONS)}")
    settings = base or TaskPlannerSettings()
    record, replay_file = _text(options, "record"), _text(options, "replay")
    if record and replay_file:
        raise InvalidInput("record and replay exclude each other")
    if record:
        settings = replace(settings, recorder=RecorderSettings("record", record))
    elif replay_file:
        settings = replace(settings, recorder=RecorderSettings("replay", replay_file))
    try:
        if planner == "llm":
            url = _text(options, "llm_url") or environ.get("SHEEPDOG_LLM_URL")
            if url or not replay_file:
                overrides: dict[str, Any] = {}
                if (t := _number(options, "llm_timeout_s")) is not None:
                    overrides["timeout_s"] = t
                if (r := _integer(options, "llm_retries")) is not None:
                    overrides["retries"] = r
                llm = LLMSettings.from_environ(
                    environ, base_url=url, model=_text(options, "llm_model"), **overrides
                )
                settings = replace(settings, llm=llm)
        vlm_url = _text(options, "vlm_url") or environ.get("SHEEPDOG_VLM_URL")
        if vlm_url:
            overrides = {}
            if (t := _number(options, "vlm_timeout_s")) is not None:
                overrides["timeout_s"] = t
            vlm = LLMSettings.from_environ(
                environ,
                base_url=vlm_url,
                model=_text(options, "vlm_model"),
                prefix="SHEEPDOG_VLM",
                **overrides,
            )
            settings = replace(settings, vlm=vlm)
        vision = settings.vision
        if (n := _integer(options, "vlm_below")) is not None:
            vision = replace(vision, vlm_below=n)
        if (n := _integer(options, "vlm_pick_below")) is not None:
            vision = replace(vision, vlm_pick_below=n)
        settings = replace(settings, vision=vision)
        if "step_deadline_s" in options:
            settings = replace(settings, step_deadline_s=_number(options, "step_deadline_s"))
    except PlannerError:
        raise
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"bad task-planner option: {exc}") from None
    if settings.step_deadline_s is not None and not 0 < settings.step_deadline_s <= 600:
        raise InvalidInput(
            f"step_deadline_s must be in (0, 600] seconds, got {settings.step_deadline_s}"
        )
    return settings


def split_task_options(params: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``params`` split into (task-planner options, everything else)."""
    task = {k: v for k, v in params.items() if k in TASK_OPTIONS or k in _SECRETS}
    rest = {k: v for k, v in params.items() if k not in task}
    return task, rest
