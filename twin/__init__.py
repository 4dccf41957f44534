"""Sheepdog twin: the PyBullet digital twin of the dual-UR3 cell and its closed loop."""
