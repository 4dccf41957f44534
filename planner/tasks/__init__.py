"""The symbolic task planner (the paper's "High-Level Symbolic Task Planner").

- ``actions``: the Table II vocabulary (grasp, herd, push, check, release) as values.
- ``state``: the task state, preconditions and effects; ``base``: ``Decision``, ``TaskPlanner``.
- ``knowledge_graph`` / ``grounding``: the scene graph (ODKG) and its text for an LLM.
- ``rules``: the deterministic default planner; ``llm`` (+ ``chat``, ``prompt``, ``exchange``,
  ``recorder``, ``validation``): the LLM planner with fallback and record/replay.
- ``vision`` / ``vlm``: the check's particle count and the optional VLM backend.
- ``factory.make_task_planner("rules"|"llm", settings)``.
"""
