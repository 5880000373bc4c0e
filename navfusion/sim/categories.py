"""Goal category sets.

Every object a house contains has a *kind*, named after its MP3D category (or a clutter kind
such as "lamp" that belongs to no goal category). A category set maps kinds to goal category
ids 0..M-1; anything else is background. Semantic probabilities everywhere in navfusion have
M + 1 channels: the M goal categories in this order, then background (index M).
"""
from __future__ import annotations

from dataclasses import dataclass

MP3D21: tuple[str, ...] = (
    "chair", "table", "picture", "cabinet", "cushion", "sofa", "bed", "chest_of_drawers",
    "plant", "sink", "toilet", "stool", "towel", "tv_monitor", "shower", "bathtub", "counter",
    "fireplace", "gym_equipment", "seating", "clothes",
)

# Gibson's 6 ObjectNav categories, with the object kind (MP3D name) each one covers.
GIBSON6: tuple[tuple[str, str], ...] = (
    ("chair", "chair"), ("couch", "sofa"), ("potted plant", "plant"), ("bed", "bed"),
    ("toilet", "toilet"), ("tv", "tv_monitor"),
)

# Kinds of clutter that no category set counts as a goal.
CLUTTER_KINDS: tuple[str, ...] = ("lamp", "box", "rug", "bookshelf_books", "bin", "vase")


@dataclass(frozen=True)
class CategorySet:
    """A named list of goal categories. `names[i]` is category i; `kinds[i]` the object kind."""

    name: str
    names: tuple[str, ...]
    kinds: tuple[str, ...]

    @property
    def num_categories(self) -> int:
        """M, the number of goal categories (probabilities have M + 1 channels)."""
        return len(self.names)

    @property
    def background(self) -> int:
        """Index of the background channel (= M)."""
        return len(self.names)

    def category_of_kind(self, kind: str) -> int:
        """Goal category id of an object kind, or -1 if the kind is no goal in this set."""
        try:
            return self.kinds.index(kind)
        except ValueError:
            return -1

    def index(self, name: str) -> int:
        """Category id of a category name (or of an object kind); raises on unknown names."""
        if name in self.names:
            return self.names.index(name)
        if name in self.kinds:
            return self.kinds.index(name)
        raise ValueError(f"unknown category {name!r} for category set {self.name!r}; "
                         f"expected one of {list(self.names)}")


CATEGORY_SETS: dict[str, CategorySet] = {
    "mp3d21": CategorySet("mp3d21", MP3D21, MP3D21),
    "gibson6": CategorySet("gibson6", tuple(n for n, _ in GIBSON6), tuple(k for _, k in GIBSON6)),
}


def get_category_set(name: str) -> CategorySet:
    """The category set called `name` ("mp3d21" or "gibson6")."""
    try:
        return CATEGORY_SETS[name]
    except KeyError:
        raise ValueError(f"unknown category set {name!r}; expected one of "
                         f"{sorted(CATEGORY_SETS)}") from None
