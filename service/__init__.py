"""Sheepdog HTTP planning service (FastAPI)."""
