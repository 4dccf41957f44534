"""Sheepdog package."""
