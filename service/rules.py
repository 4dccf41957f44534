"""The rejections JSON Schema cannot state, per route, published in the OpenAPI document.

The schema states sizes, bounds, required fields, distinct points (``uniqueItems``) and the
exact text of multipart option fields (``pattern``). What it cannot say is listed here: a
request the schema admits may still answer one of these, and nothing else but 2xx (or a
401/404/409/429/503 the operation documents). Each operation carries its rules as the
``x-rejections`` extension (``status``, problem ``type``, a ``detail`` fragment, the
rule in words), and its 422/415 response description spells them out.
"""

from __future__ import annotations

from dataclasses import dataclass

from service.errors import TYPE_PREFIX


@dataclass(frozen=True)
class Rejection:
    """One documented rejection of schema-valid input.

    Attributes:
        status: HTTP status (415 or 422).
        slug: the problem ``type`` after ``urn:sheepdog:problem:``.
        detail: a fragment the problem's ``detail`` contains.
        rule: the rule in words.
    """

    status: int
    slug: str
    detail: str
    rule: str

    def to_openapi(self) -> dict[str, object]:
        return {
            "status": self.status,
            "type": TYPE_PREFIX + self.slug,
            "detail": self.detail,
            "rule": self.rule,
        }


_IMAGE = (
    Rejection(415, "unsupported-media-type", "", "the image bytes must really be PNG or JPEG"),
    Rejection(
        422,
        "invalid-image",
        "",
        "the image must be complete and decodable, at least 8x8 and at most "
        "max_image_pixels pixels (from its header)",
    ),
    Rejection(422, "no-particles-found", "", "the image must show particles"),
)
_RADIUS = Rejection(
    422,
    "invalid-input",
    "radius_px must be at least 1 pixel",
    "the scene must span fewer than 4096 particle radii (its raster must resolve a particle)",
)
_WALLS = Rejection(
    422, "invalid-input", "every wall needs a length", "a wall is at least 1e-6 m long"
)
_FORM_WALLS = Rejection(
    422,
    "validation-error",
    "a wall's two ends must differ",
    "in the multipart text of walls, a wall's two ends differ (JSON bodies say it with "
    "uniqueItems; a pattern cannot)",
)

#: (method, path) -> the rules of that operation.
RULES: dict[tuple[str, str], tuple[Rejection, ...]] = {
    ("POST", "/v1/analyze"): (*_IMAGE, _RADIUS),
    ("POST", "/v1/analyze:batch"): (
        Rejection(
            422,
            "invalid-scene",
            "radius_px must be at least 1 pixel",
            "each scene must span fewer than 4096 particle radii (the detail names the scene)",
        ),
    ),
    ("POST", "/v1/cohesion"): (
        Rejection(
            422,
            "degenerate-contour",
            "",
            "the polygon must enclose an area (not all its points on one line)",
        ),
    ),
    ("POST", "/v1/refine"): (
        Rejection(
            422,
            "invalid-input",
            "waypoints coincide with the start",
            "the waypoints must not all lie at the start (within 1e-9 m)",
        ),
        _WALLS,
    ),
    ("POST", "/v1/plan"): (
        *_IMAGE,
        _RADIUS,
        _WALLS,
        _FORM_WALLS,
        Rejection(422, "gate-inside-group", "", "the gate must not lie inside the main group"),
        Rejection(
            422,
            "invalid-request",
            "planning needs the table frame",
            "an image needs a homography (H_table_pixel, given or configured)",
        ),
        Rejection(
            422,
            "invalid-request",
            'planner "llm" is not configured',
            '"planner": "llm" needs an LLM in the server\'s settings (SHEEPDOG_LLM_URL)',
        ),
    ),
    ("POST", "/v1/evaluations"): (
        Rejection(422, "validation-error", "seeds must be [a, b] with a < b", "seeds a < b"),
        Rejection(
            422,
            "validation-error",
            "particles must be [min, max] with min <= max",
            "particle counts min <= max",
        ),
        Rejection(
            422,
            "invalid-request",
            "rollouts (seeds x strategies); at most",
            "at most max_rollouts_per_job rollouts, (b - a) x strategies",
        ),
    ),
}


def describe(rules: tuple[Rejection, ...]) -> str:
    """The rules as a Markdown list for a response description."""
    return "\n".join(f"- {r.status} `{r.slug}`: {r.rule}" for r in rules)
