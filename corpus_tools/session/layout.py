"""Marker layouts: which markers a pattern has, their regions, roles and template positions.

A layout table (``config/layouts/*.tsv``) has one row per marker: ``name``, ``region``,
``side`` (``l`` speaker's left, ``r`` right, ``m`` midline), ``role`` (``head_ref``: rigid
with the skull, used to remove head motion; ``neck_ref``: rigid with the torso, used for
the neck frame; ``face``; ``neck``), ``patterns`` (comma-separated marker patterns the
marker belongs to) and ``x_mm, y_mm, z_mm``, its nominal position on the template head.

The template head frame: origin at the midpoint of the two temple markers, +x towards the
speaker's left, +y up, +z forward (out of the face). Normalized corpus markers are
expressed in this frame (see :mod:`corpus_tools.headmotion.reference`).
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from corpus_tools.checks import check_option
from corpus_tools.errors import CorpusError
from corpus_tools.textio import read_marker_rows

ROLES = ("head_ref", "neck_ref", "face", "neck")
SIDES = ("l", "r", "m")
PATTERNS = ("full", "half", "forehead")
REGIONS = ("eyebrow", "eye", "nose", "lip", "cheek", "contour", "jaw", "neck", "forehead")
COLUMNS = ("name", "region", "side", "role", "patterns", "x_mm", "y_mm", "z_mm")


@dataclass(frozen=True)
class Marker:
    """One marker of a layout."""

    name: str
    region: str
    side: str
    role: str
    patterns: tuple[str, ...]
    template_mm: tuple[float, float, float]


@dataclass(frozen=True)
class Layout:
    """A marker layout, in table order (the order every product uses)."""

    name: str
    markers: tuple[Marker, ...]

    def for_pattern(self, pattern: str) -> Layout:
        """The markers of one pattern, in layout order."""
        check_option("pattern", pattern, PATTERNS)
        return Layout(self.name, tuple(m for m in self.markers if pattern in m.patterns))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.markers)

    def names_with_role(self, *roles: str) -> tuple[str, ...]:
        """Names of the markers whose role is one of ``roles``, in layout order."""
        return tuple(m.name for m in self.markers if m.role in roles)

    def template(self, names: tuple[str, ...] | None = None) -> np.ndarray:
        """Template positions, shape (n_markers, 3), mm, in layout order or ``names``."""
        by_name = {m.name: m for m in self.markers}
        chosen = self.names if names is None else names
        return np.array([by_name[n].template_mm for n in chosen], dtype=np.float64)

    def region_of(self) -> dict[str, str]:
        return {m.name: m.region for m in self.markers}


def read_layout(path: str | PathLike[str]) -> Layout:
    """Read and check a layout table; every problem names the file and line."""
    path = Path(path)
    markers = []
    for row, name, xyz in read_marker_rows(path, COLUMNS, "name", "template position"):
        where = f"line {row['_line']}"
        for column, allowed in (("role", ROLES), ("side", SIDES), ("region", REGIONS)):
            check_option(
                f"marker {name!r}: {column}", row[column], allowed, path=path, item=where
            )
        patterns = tuple(p for p in row["patterns"].split(",") if p)
        unknown = [p for p in patterns if p not in PATTERNS]
        if unknown or not patterns:
            raise CorpusError(
                f"marker {name!r}: patterns {row['patterns']!r} must be a comma list of "
                f"{', '.join(PATTERNS)}",
                path=path,
                item=where,
            )
        markers.append(Marker(name, row["region"], row["side"], row["role"], patterns, xyz))
    return Layout(path.stem, tuple(markers))
