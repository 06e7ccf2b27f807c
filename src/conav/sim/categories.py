"""Raw category names (HM3D labels, procedural names) -> the six ObjectNav goal categories.

The synonym table follows the grouping of the mpcat40 categories that HM3D ObjectNav uses: a name maps
to a goal category only if an ObjectNav annotator would count it as one. Decisions worth stating:

- ``stool`` (and bar stool, foot stool) is **not** a chair: mpcat40 keeps "stool" as its own category,
  and HM3D ObjectNav episodes for "chair" do not include stools.
- ``sofa chair`` / ``armchair`` are chairs (seats for one person), ``sofa``/``couch``/``sectional`` and
  ``loveseat`` are sofas.
- ``monitor`` counts as tv_monitor (mpcat40 "tv_monitor" covers TVs and computer screens).
- ``flower pot``/``flowerpot`` counts as plant (HM3D annotators label potted plants so); "flower vase"
  and artificial "flowers" without a pot do not.

Lookup is insensitive to case, underscores, hyphens and repeated spaces.
"""

from __future__ import annotations

import re

from conav.core.types import GOAL_CATEGORIES

_SYNONYMS: dict[str, tuple[str, ...]] = {
    "chair": (
        "chair",
        "chairs",
        "armchair",
        "arm chair",
        "office chair",
        "desk chair",
        "dining chair",
        "kitchen chair",
        "swivel chair",
        "rocking chair",
        "folding chair",
        "lounge chair",
        "sofa chair",
        "recliner",
        "computer chair",
        "high chair",
        "deck chair",
    ),
    "bed": ("bed", "double bed", "single bed", "queen bed", "king bed", "bunk bed", "twin bed", "beds"),
    "plant": (
        "plant",
        "plants",
        "potted plant",
        "houseplant",
        "house plant",
        "indoor plant",
        "flower pot",
        "flowerpot",
        "plant pot",
        "pot plant",
        "bonsai",
        "cactus",
        "succulent",
    ),
    "toilet": ("toilet", "toilet seat", "toilet bowl", "wc"),
    "tv_monitor": (
        "tv",
        "television",
        "tv monitor",
        "tv screen",
        "tv set",
        "flat screen tv",
        "monitor",
        "computer monitor",
        "tv_monitor",
    ),
    "sofa": ("sofa", "couch", "sectional", "sectional sofa", "loveseat", "love seat", "settee"),
}


def normalise_name(raw_name: str) -> str:
    """Lower-case, underscores/hyphens to spaces, single spaces, no surrounding spaces or quotes."""
    s = raw_name.strip().strip('"').lower().replace("_", " ").replace("-", " ")
    return re.sub(r"\s+", " ", s).strip()


#: normalised raw name -> goal category
SYNONYMS: dict[str, str] = {normalise_name(n): goal for goal, names in _SYNONYMS.items() for n in names}
assert set(SYNONYMS.values()) == set(GOAL_CATEGORIES)


def goal_category_of(raw_name: str) -> str | None:
    """The goal category a raw name stands for, or None (e.g. ``"Potted Plant"`` -> ``"plant"``)."""
    return SYNONYMS.get(normalise_name(raw_name))


#: fixed, plausible RGB colour of every procedural category (structure included)
CATEGORY_COLORS: dict[str, tuple[int, int, int]] = {
    # structure
    "floor": (150, 120, 90),
    "wall": (225, 218, 200),
    "ceiling": (240, 240, 236),
    "door_frame": (120, 85, 55),
    # goal categories (procedural names)
    "chair": (140, 90, 50),
    "dining_chair": (125, 80, 45),
    "office_chair": (40, 40, 45),
    "armchair": (150, 60, 55),
    "bed": (120, 80, 50),
    "plant": (45, 130, 50),
    "toilet": (245, 245, 245),
    "tv": (20, 20, 24),
    "monitor": (30, 30, 35),
    "sofa": (70, 90, 140),
    # context categories
    "table": (160, 110, 65),
    "dining_table": (150, 100, 60),
    "coffee_table": (110, 75, 45),
    "desk": (180, 150, 110),
    "sink": (230, 232, 235),
    "bathtub": (240, 240, 242),
    "counter": (200, 195, 185),
    "fridge": (215, 220, 225),
    "stove": (60, 60, 62),
    "wardrobe": (170, 130, 90),
    "nightstand": (140, 100, 65),
    "bookshelf": (105, 70, 40),
    "cabinet": (185, 160, 125),
    "tv_stand": (90, 65, 45),
    "shower": (200, 220, 230),
    "washing_machine": (235, 235, 235),
}
