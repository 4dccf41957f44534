"""The symbolic task planner: action vocabulary, scene knowledge graph, rule and LLM backends."""
