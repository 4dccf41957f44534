"""Sheepdog robot-side executor (UR3 over RTDE, twin dry-run backend)."""
