"""Kinds of particle the twin can load: colours, the table under them, and a size spread.

A kind is what a user points the camera at: ``candy`` (the paper's saturated candies on
the grey table; every size equal, the default, unchanged), ``pale`` (rice-like pale grains
on a dark table) and ``dark`` (bean-like dark grains on the grey table). ``pale`` and
``dark`` particles also differ in size: each radius is drawn uniformly within
``size_spread`` (+-10 %) of the workspace's nominal radius, from the episode's seed.
"""

from __future__ import annotations

from dataclasses import dataclass

from twin.errors import InvalidConfig

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class ParticleKind:
    """One kind of particle.

    Attributes:
        name: the kind's name.
        colours: particle colours (RGB 0..1), drawn per particle.
        table_rgb: the table top's colour (RGB 0..1), or None for the URDF's grey.
        size_spread: relative half-width of the uniform radius spread (0: all equal).
    """

    name: str
    colours: tuple[RGB, ...]
    table_rgb: RGB | None = None
    size_spread: float = 0.0


CANDY = ParticleKind(
    "candy",
    (
        (0.90, 0.10, 0.10),  # red
        (0.95, 0.55, 0.05),  # orange
        (0.92, 0.85, 0.08),  # yellow
        (0.10, 0.75, 0.15),  # green
        (0.10, 0.30, 0.95),  # blue
        (0.85, 0.10, 0.80),  # magenta
    ),
)
PALE = ParticleKind(
    "pale",
    ((0.96, 0.95, 0.90), (0.93, 0.89, 0.80), (0.88, 0.86, 0.80)),  # rice, cream, oat
    table_rgb=(0.16, 0.16, 0.17),
    size_spread=0.10,
)
DARK = ParticleKind(
    "dark",
    ((0.20, 0.12, 0.09), (0.12, 0.10, 0.10), (0.28, 0.16, 0.10)),  # bean, black bean, brown
    size_spread=0.10,
)
KINDS: dict[str, ParticleKind] = {k.name: k for k in (CANDY, PALE, DARK)}
KIND_NAMES = tuple(KINDS)


def particle_kind(name: object) -> ParticleKind:
    """The kind called ``name``.

    Raises:
        InvalidConfig: unknown name.
    """
    if not isinstance(name, str) or name not in KINDS:
        raise InvalidConfig(f"particle kind must be one of {KIND_NAMES}, got {name!r}")
    return KINDS[name]
