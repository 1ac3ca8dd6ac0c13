"""Sonar surface materials: the named roughness settings of the simulated sonar, the check of a
material given by name or number, and the surfaces of a vector world that have their own.

A material is the probability ``p0`` in [0, 1] that a surface met at normal incidence returns
a diffuse echo; beyond the critical angle, at incidence ``phi``, the sonar hears it with
probability ``p0 ** (1 / cos(phi) ** 2)`` (the law and its sources are in
:class:`mapbench.sim.SonarModel` and ``crates/mapbench-core/src/sonar.rs``: Lambert's law of
rough-surface backscatter, H. Medwin and C. S. Clay, "Fundamentals of Acoustical
Oceanography", Academic Press 1998, and Rayleigh-distributed echo amplitudes against a fixed
detection threshold). It is given as a name of :data:`SURFACES` or as the number itself.

>>> material_p0("rough", "wall"), material_p0(0.25, "wall")
(0.95, 0.25)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import shapely

from mapbench import checks
from mapbench.errors import InvalidInputError

if TYPE_CHECKING:
    from shapely.geometry import Polygon

__all__ = ["MAX_MATERIALS", "SURFACES", "Material", "Surface", "check_material", "material_p0"]

#: Named surfaces: the probability of a diffuse echo at normal incidence, ``p0``, of the sonar's
#: rough-surface law ``p0 ** (1 / cos(phi) ** 2)`` (see :class:`mapbench.sim.SonarModel`).
#: ``"mirror"`` is the perfect specular reflector (no diffuse echo at all), the simulator's
#: model before surfaces had a roughness. The other values are settings chosen to span the
#: range from glossy to rough, not measurements: ``"smooth"`` for glass, metal and gloss paint,
#: ``"default"`` for ordinary indoor walls (matt paint on plaster, doors, furniture),
#: ``"rough"`` for brick, concrete block, fabric and cluttered shelves.
SURFACES: dict[str, float] = {"mirror": 0.0, "smooth": 0.2, "default": 0.6, "rough": 0.95}

#: Most distinct materials one world's surfaces may have (the sonar kernel's index is a byte,
#: and index 0 is the sonar's default).
MAX_MATERIALS = 255

#: A material: a name of :data:`SURFACES` or ``p0`` itself.
Material = str | float


def check_material(material: object, what: str) -> Material:
    """``material`` when it is a name of :data:`SURFACES` or a number in [0, 1] (returned as a
    float); otherwise an :class:`~mapbench.errors.InvalidInputError` naming ``what``."""
    expected = f"expected one of {', '.join(SURFACES)} or a number in [0, 1]"
    if isinstance(material, str):
        if material not in SURFACES:
            raise InvalidInputError(
                f"{what}: unknown material {checks.short(material)}; {expected}"
            )
        return material
    if (
        isinstance(material, bool)
        or not isinstance(material, (int, float))
        or not (math.isfinite(material) and 0.0 <= material <= 1.0)
    ):
        raise InvalidInputError(f"{what}: material {checks.short(material)}; {expected}")
    return float(material)


def material_p0(material: object, what: str) -> float:
    """The probability ``p0`` of a material (checked as :func:`check_material` does)."""
    m = check_material(material, what)
    return SURFACES[m] if isinstance(m, str) else m


@dataclass(frozen=True)
class Surface:
    """A named part of a vector world's walls: every non-free cell whose centre lies in
    ``region`` has ``material`` (``None``: the sonar's default, ``[sonar] surface``).

    Parameters
    ----------
    name : str
        What the part is called in messages and in :meth:`World.with_materials
        <mapbench.worlds.World.with_materials>` (``"obstacle 3"``, ``"glass wall"``).
    region : shapely Polygon
        Where it is [m]; an obstacle's region is the obstacle itself.
    material : str or float, optional
        A name of :data:`SURFACES` or ``p0`` in [0, 1]; default ``None``.
    """

    name: str
    region: Polygon = field(repr=False)
    material: Material | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InvalidInputError(
                f"a surface's name must be a non-empty string, got {checks.short(self.name)}"
            )
        if not isinstance(self.region, shapely.Polygon) or self.region.is_empty:
            raise InvalidInputError(f"surface {checks.short(self.name)}: region must be a polygon")
        if self.material is not None:
            what = f"surface {checks.short(self.name)}"
            object.__setattr__(self, "material", check_material(self.material, what))
