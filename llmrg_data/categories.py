"""The one category vocabulary: dataset categories and plain words -> groups, for methods and the scorer.

    category_group("vehicle.bus.rigid")             # "bus" (nuScenes names and detector labels alike)
    category_group("vehicle.trailer")               # "trailer" (the nuScenes detection classes, 15 groups)
    display_name("human.pedestrian.adult")          # "pedestrian"
    mentioned_groups("park behind the silver van")  # ["car"]  (nuScenes files vans under car)
    breakdown_group("vehicle.trailer")              # "truck" (the scorer's coarser breakdown)
    group_codes(pa.array([...]))                    # (codes, BREAKDOWN_GROUPS), one lookup per distinct name
    group_codes(names, {"cup": "container"})        # (codes, ("container", "unknown")): a capture's own groups

The groups follow the nuScenes category tree and its detection classes (vans, SUVs and jeeps are
cars; pick-ups and lorries are trucks; scooters are motorcycles); methods match expressions and
candidates with them. The scorer breaks results down by the coarser :data:`BREAKDOWN_GROUPS`,
declared below as a map from each group (trailers and construction vehicles are trucks, emergency
vehicles are cars as the police cars of Talk2Car are, bicycles and motorcycles are one group,
everything else is ``other``; a missing or empty name is ``unknown``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping

import numpy as np
import pyarrow as pa

# group -> words (singular; a trailing "s"/"es" is accepted) that name it in an expression.
GROUP_WORDS: dict[str, tuple[str, ...]] = {
    "car": (
        "car",
        "sedan",
        "suv",
        "jeep",
        "van",
        "minivan",
        "hatchback",
        "wagon",
        "taxi",
        "cab",
        "vehicle",
        "coupe",
        "convertible",
        "automobile",
        "saloon",
        "limo",
        "limousine",
    ),
    "truck": ("truck", "lorry", "pickup", "pick-up", "semi", "tractor"),
    "bus": ("bus", "buses", "coach", "shuttle", "minibus", "tram"),
    "trailer": ("trailer", "caravan", "camper", "rv"),
    "construction_vehicle": ("excavator", "bulldozer", "crane", "digger", "forklift", "roller"),
    "emergency_vehicle": ("ambulance", "firetruck", "fire truck", "fire engine", "police car"),
    "motorcycle": ("motorcycle", "motorbike", "scooter", "moped", "motorcyclist"),
    "bicycle": ("bicycle", "bike", "cyclist", "biker", "bicyclist", "rider"),
    "pedestrian": (
        "pedestrian",
        "person",
        "man",
        "men",
        "woman",
        "women",
        "people",
        "guy",
        "lady",
        "kid",
        "child",
        "children",
        "boy",
        "girl",
        "walker",
        "jogger",
        "officer",
        "worker",
        "policeman",
        "cop",
        "human",
        "adult",
    ),
    "traffic_cone": ("cone", "traffic cone", "pylon"),
    "barrier": ("barrier", "barricade", "fence"),
    "pushable_pullable": (
        "cart",
        "trolley",
        "dolly",
        "wheelbarrow",
        "stroller",
        "pram",
        "wheelchair",
        "bin",
        "trash can",
        "dumpster",
    ),
    "bicycle_rack": ("bicycle rack", "bike rack"),
    "debris": ("debris",),
    "animal": ("animal", "dog", "cat", "horse", "bird"),
}

# nuScenes / detector category -> group (longest matching prefix or exact label wins).
_CATEGORY_GROUPS: dict[str, str] = {
    "vehicle.car": "car",
    "vehicle.truck": "truck",
    "vehicle.bus": "bus",
    "vehicle.trailer": "trailer",
    "vehicle.construction": "construction_vehicle",
    "vehicle.emergency": "emergency_vehicle",
    "vehicle.motorcycle": "motorcycle",
    "vehicle.bicycle": "bicycle",
    "human.pedestrian": "pedestrian",
    "movable_object.trafficcone": "traffic_cone",
    "movable_object.barrier": "barrier",
    "movable_object.pushable_pullable": "pushable_pullable",
    "movable_object.debris": "debris",
    "static_object.bicycle_rack": "bicycle_rack",
    "animal": "animal",
}

_DISPLAY: dict[str, str] = {
    "construction_vehicle": "construction vehicle",
    "emergency_vehicle": "emergency vehicle",
    "traffic_cone": "traffic cone",
    "pushable_pullable": "cart",
    "bicycle_rack": "bicycle rack",
}


def category_group(category: str | None) -> str | None:
    """The group of a dataset category or a detector label (``None`` when unknown)."""
    if not category:
        return None
    name = str(category).strip().lower()
    best = None
    for prefix, group in _CATEGORY_GROUPS.items():
        if (name == prefix or name.startswith(prefix + ".")) and (best is None or len(prefix) > len(best[0])):
            best = (prefix, group)
    if best is not None:
        return best[1]
    plain = name.replace("_", " ").replace(".", " ")
    if plain.replace(" ", "_") in GROUP_WORDS:
        return plain.replace(" ", "_")
    groups = mentioned_groups(plain)
    return groups[0] if groups else None


def display_name(category: str | None) -> str:
    """A short plain name for prompts: ``vehicle.car`` -> ``car``; unknown labels pass through."""
    if not category:
        return "object"
    name = str(category).strip()
    group = None
    lowered = name.lower()
    for prefix, candidate_group in _CATEGORY_GROUPS.items():
        if lowered == prefix or lowered.startswith(prefix + "."):
            group = candidate_group
    if group is not None:
        if group == "pedestrian" and lowered.endswith(("police_officer", "construction_worker")):
            return lowered.rsplit(".", 1)[-1].replace("_", " ")
        return _DISPLAY.get(group, group)
    if lowered.isdigit():
        return "object"
    return name.replace("_", " ")


def _word_pattern(word: str) -> re.Pattern[str]:
    return re.compile(r"\b" + re.escape(word).replace(r"\ ", r"\s+") + r"(?:s|es)?\b", re.IGNORECASE)


_PATTERNS = [(group, _word_pattern(word)) for group, words in GROUP_WORDS.items() for word in words]


def mentioned_groups(expression: str) -> list[str]:
    """The groups an expression names, in order of first mention (multi-word names first)."""
    hits: list[tuple[int, int, str]] = []
    for group, pattern in _PATTERNS:
        for match in pattern.finditer(expression):
            hits.append((match.start(), -(match.end() - match.start()), group))
    hits.sort()
    taken: list[tuple[int, int]] = []
    groups: list[str] = []
    for start, negative_length, group in hits:
        end = start - negative_length
        if any(start < e and end > s for s, e in taken):
            continue
        taken.append((start, end))
        if group not in groups:
            groups.append(group)
    return groups


def mentioned_labels(expression: str, labels: list[str]) -> list[str]:
    """The ``labels`` (a dataset's own category names, e.g. a lab's COCO categories) that the
    expression names as words, in order of first mention; for labels outside :data:`GROUP_WORDS`."""
    found = []
    for label in dict.fromkeys(label for label in labels if label):
        match = _word_pattern(label.replace("_", " ")).search(expression)
        if match is not None:
            found.append((match.start(), label))
    return [label for _, label in sorted(found)]


BREAKDOWN_GROUPS = ("car", "truck", "bus", "pedestrian", "cyclist/motorcycle", "other", "unknown")
_BREAKDOWN: dict[str, str] = {
    "car": "car",
    "emergency_vehicle": "car",
    "truck": "truck",
    "trailer": "truck",
    "construction_vehicle": "truck",
    "bus": "bus",
    "pedestrian": "pedestrian",
    "bicycle": "cyclist/motorcycle",
    "motorcycle": "cyclist/motorcycle",
}


def breakdown_group(category: str | None) -> str:
    """The scorer's breakdown group of a category name (see the module docstring)."""
    if category is None or not str(category).strip():
        return "unknown"
    return _BREAKDOWN.get(category_group(category) or "", "other")


def group_codes(
    values: pa.Array | pa.ChunkedArray, groups: Mapping[str, str] | None = None
) -> tuple[np.ndarray, tuple[str, ...]]:
    """The breakdown group of each category name: (int codes, the group labels they index), one
    lookup per distinct name. The labels are :data:`BREAKDOWN_GROUPS`; with ``groups`` (a
    capture's own {category name: group}, its metadata's ``category_groups``), its sorted groups
    plus ``unknown`` for every other name. The scorer's one category-group rule."""
    import pyarrow.compute as pc

    from llmrg_data.arrow import integers, one_array

    labels = (*sorted(set(groups.values())), "unknown") if groups else BREAKDOWN_GROUPS
    values = one_array(values)
    if len(values) == 0:
        return np.zeros(0, dtype=np.int64 if groups else np.int8), labels
    encoded = values if pa.types.is_dictionary(values.type) else pc.dictionary_encode(values)
    names = encoded.dictionary.to_pylist()
    unknown = len(labels) - 1
    if groups:
        codes = [labels.index(groups[name]) if name in groups else unknown for name in names]
    else:
        codes = [BREAKDOWN_GROUPS.index(breakdown_group(name)) for name in names]
    lookup = np.array([*codes, unknown], dtype=np.int64 if groups else np.int8)
    return lookup[integers(encoded.indices, fill=len(names))], labels
