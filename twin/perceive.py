"""The loop's eyes, now ``planner.camera_scene`` (the one image -> Scene route of the loop and
the service's ``/v1/plan``); re-exported here for the twin's callers."""

from planner.camera_scene import (
    LOOP_PIXELS_PER_RADIUS,
    TABLE_MARGIN_M,
    Perceived,
    centres_from_image,
    perceive,
    perceive_image,
)

__all__ = [
    "LOOP_PIXELS_PER_RADIUS",
    "TABLE_MARGIN_M",
    "Perceived",
    "centres_from_image",
    "perceive",
    "perceive_image",
]
