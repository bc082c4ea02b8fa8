"""Category groups: nuScenes names (and plain words) -> car, truck, bus, pedestrian, cyclist/motorcycle, other.

    category_group("vehicle.bus.rigid")      # "bus"
    category_group("person")                 # "pedestrian"
    group_array(pa.array([...]))             # numpy array of group names, one per value (vectorised)

Rules, in order (the name is lower-cased, ``_``/``-`` become spaces, surrounding space dropped):

1. ``None`` or empty -> ``unknown``.
2. A nuScenes name (dotted) is looked up in :data:`NUSCENES_GROUPS` by its longest matching
   prefix: ``vehicle.car``, ``vehicle.emergency.police`` -> car; ``vehicle.truck``,
   ``vehicle.trailer``, ``vehicle.construction``, ``vehicle.emergency.ambulance`` -> truck;
   ``vehicle.bus`` (bendy, rigid) -> bus; ``human.pedestrian`` (every subclass) -> pedestrian;
   ``vehicle.bicycle``, ``vehicle.motorcycle`` -> cyclist/motorcycle; every other nuScenes name
   (``animal``, ``movable_object.*``, ``static_object.*``, ``vehicle.ego``) -> other.
3. Otherwise the whole name, then its last word, then that word without a plural ``s``/``es``,
   is looked up in :data:`WORD_GROUPS` (plain words used by robot data, detectors and the demo:
   "car", "van", "person", "bike", the nuScenes detection classes "construction_vehicle",
   "traffic_cone", COCO's "motorcycle", ...).
4. Anything else -> other.

Vans, SUVs and pick-ups follow nuScenes: vans and SUVs are cars, pick-ups are trucks.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pyarrow as pa

from evaluators.arrow import one_array

GROUPS = ("car", "truck", "bus", "pedestrian", "cyclist/motorcycle", "other", "unknown")

NUSCENES_GROUPS: dict[str, str] = {
    "vehicle.car": "car",
    "vehicle.emergency.police": "car",
    "vehicle.emergency.ambulance": "truck",
    "vehicle.truck": "truck",
    "vehicle.trailer": "truck",
    "vehicle.construction": "truck",
    "vehicle.bus": "bus",
    "human.pedestrian": "pedestrian",
    "vehicle.bicycle": "cyclist/motorcycle",
    "vehicle.motorcycle": "cyclist/motorcycle",
}

_WORDS: dict[str, tuple[str, ...]] = {
    "car": (
        "car",
        "sedan",
        "saloon",
        "hatchback",
        "coupe",
        "convertible",
        "wagon",
        "suv",
        "van",
        "minivan",
        "taxi",
        "cab",
        "jeep",
        "limo",
        "limousine",
        "automobile",
        "vehicle",
        "police car",
        "police vehicle",
    ),
    "truck": (
        "truck",
        "lorry",
        "pickup",
        "pickup truck",
        "pick up truck",
        "semi",
        "trailer",
        "caravan",
        "camper",
        "rv",
        "tractor",
        "excavator",
        "bulldozer",
        "crane",
        "forklift",
        "digger",
        "construction vehicle",
        "ambulance",
        "fire truck",
        "fire engine",
        "tow truck",
    ),
    "bus": ("bus", "coach", "minibus", "school bus", "city bus", "tram"),
    "pedestrian": (
        "pedestrian",
        "person",
        "people",
        "human",
        "man",
        "men",
        "woman",
        "women",
        "adult",
        "child",
        "children",
        "kid",
        "boy",
        "girl",
        "guy",
        "lady",
        "worker",
        "construction worker",
        "police officer",
        "policeman",
        "officer",
        "stroller",
        "wheelchair",
    ),
    "cyclist/motorcycle": (
        "cyclist",
        "bicyclist",
        "bicycle",
        "bike",
        "biker",
        "motorcycle",
        "motorbike",
        "motorcyclist",
        "scooter",
        "moped",
        "rider",
    ),
}
WORD_GROUPS: dict[str, str] = {word: group for group, words in _WORDS.items() for word in words}


@lru_cache(maxsize=4096)
def category_group(name: str | None) -> str:
    """The group of one category name (see the module docstring for the rules)."""
    if name is None:
        return "unknown"
    text = str(name).strip().lower()
    if not text:
        return "unknown"
    if "." in text or text in ("animal",):
        for prefix in sorted(NUSCENES_GROUPS, key=len, reverse=True):
            if text == prefix or text.startswith(prefix + "."):
                return NUSCENES_GROUPS[prefix]
        if text.split(".")[0] in ("vehicle", "human", "animal", "movable_object", "static_object", "flat"):
            return "other"
    words = text.replace("_", " ").replace("-", " ").split()
    if not words:
        return "unknown"
    phrase = " ".join(words)
    for key in (phrase, words[-1]):
        if key in WORD_GROUPS:
            return WORD_GROUPS[key]
    last = words[-1]
    for stem in (last[:-2] if last.endswith("es") else None, last[:-1] if last.endswith("s") else None):
        if stem and stem in WORD_GROUPS:
            return WORD_GROUPS[stem]
    return "other"


def group_codes(values: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """Category groups as int codes into :data:`GROUPS`, one lookup per distinct value."""
    import pyarrow.compute as pc

    from evaluators.arrow import integers

    if isinstance(values, pa.ChunkedArray):
        values = one_array(values)
    if len(values) == 0:
        return np.zeros(0, dtype=np.int8)
    encoded = values if pa.types.is_dictionary(values.type) else pc.dictionary_encode(values)
    names = encoded.dictionary.to_pylist()
    lookup = np.array([GROUPS.index(category_group(n)) for n in names] + [GROUPS.index("unknown")], dtype=np.int8)
    return lookup[integers(encoded.indices, fill=len(names))]


def group_array(values: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """Category group names for an arrow string array (an object array), vectorised."""
    return np.array(GROUPS, dtype=object)[group_codes(values)]
