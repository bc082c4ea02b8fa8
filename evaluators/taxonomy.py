"""Expression types: a deterministic, versioned, multi-label taxonomy of referring expressions.

    expression_tags("follow the car in front of us in the left lane")   # ["spatial"]
    expression_tags("park behind the van")                              # ["category-only"]
    expression_tags("pull up next to the man walking his dog")          # ["action"]
    tags_for(list_of_texts)                                             # one list per text, cached per text
    TAXONOMY_VERSION                                                    # stored in every result

The tags say how the expression identifies its *referent*, so the rules read the sentence's
structure, not just its words:

1. **Tokens.** Lower-case; contractions expanded ("it's" -> "it is", "let's" -> "let us"); a
   possessive "'s" dropped; hyphenated words split ("silver-colored" -> "silver colored") except
   :data:`HYPHEN_WORDS`; then the multi-word phrases of :data:`PHRASES` ("in front of",
   "next to", "traffic cone", "parking lot", "our car", ...) become single tokens. Clauses end
   at ``. ! ? ; :``.
2. **Mentions.** A token of :data:`OBJECT_NOUNS` (vehicles, people, cones, barriers, animals,
   ...) or "one" after a determiner/adjective ("the white one") is a mention of an object.
   "us", "we", "me", "our car", and "the car"/"the vehicle" right after a driving verb of
   :data:`EGO_VERBS` ("park the car behind ...") are the ego vehicle, never a mention.
3. **The referent** is the first mention. Later "one" mentions ("..., the one on the right")
   and pronouns followed by a copula or an action ("he is on the left", "it is parked") refer
   to it too; their modifiers count.
4. **Modifiers of the referent** are read from its noun phrase (the adjectives before the
   noun, back to the determiner) and from the chain of phrases right after it: prepositional
   phrases, participles, relative clauses ("that is", "who is"), "the one ..." and copulas
   ("is red", "is parked"). The chain stops at a clause end, at a comma or "and" not followed
   by a relative/participle, or at any other word. Words elsewhere in the sentence (the car's
   own manoeuvre, "turn left", "take a right"; the destination preposition before the
   referent, "park *behind* the van") are not modifiers.
5. **Tags** (multi-label; the order below is the output order):

   - ``color``: a colour word of :data:`COLORS` in the referent's noun phrase, after a copula
     ("is red"), or in its clothing/accessory ("the man in the red shirt", "in red").
   - ``spatial``: the referent is located relative to the viewer or the scene: a spatial
     adjective before the noun ("the left car"), a bare direction after it ("the car ahead",
     "the truck in front", "over there"), or a spatial preposition whose anchor is the ego
     vehicle ("in front of us", "on our right"), a direction ("on the left", "to the right")
     or the road layout of :data:`LAYOUT_WORDS` ("in the left lane", "on the other side of the
     street", "at the corner"). A clause-initial spatial phrase before "there is"/"is" also
     counts ("on the left there is a man").
   - ``relational``: the referent is located relative to *another object*: a spatial
     preposition of :data:`SPATIAL_PREPS` whose anchor is an object, a landmark of
     :data:`LANDMARK_WORDS`, a pronoun or any other noun ("the car behind the truck", "the
     man next to the bus stop", "between the two vans"), or "with" + an object ("the woman
     with the dog"). "us"/"me" and the road are not another object.
   - ``ordinal``: a word of :data:`ORDINALS` (first, second, last, next, closest, biggest,
     leftmost, ...) in the referent's noun phrase or right after it ("the one closest to us").
   - ``action``: a word of :data:`ACTIONS` describing the referent: a participle right after
     it or after "that/who/which is" ("the car parked on the right", "the man who is walking"),
     a participle adjective before it ("the parked car", "the oncoming truck"), or "is" +
     participle ("the taxi ... is stopping"). The ego vehicle's verbs ("keep following the
     car") are not actions of the referent.
   - ``category-only``: none of the above (the referent is named by its category alone,
     perhaps with a size word: "park behind the van", "follow that big truck").

   Clothing and carried things (:data:`CLOTHING_WORDS`, :data:`ACCESSORY_WORDS`) after
   "in"/"on"/"with"/"wearing" describe the referent's look, not a location: "the man in a
   wheelchair" is not relational, "the man in the red jacket" is ``color``.

Changing any rule or word list changes :data:`TAXONOMY_VERSION`.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from functools import lru_cache

TAXONOMY_VERSION = "1.0"
TAGS = ("color", "spatial", "relational", "ordinal", "action", "category-only")


def _words(text: str) -> frozenset[str]:
    return frozenset(text.split())


CONTRACTIONS = {
    "it's": "it is",
    "there's": "there is",
    "here's": "here is",
    "he's": "he is",
    "she's": "she is",
    "that's": "that is",
    "who's": "who is",
    "what's": "what is",
    "where's": "where is",
    "let's": "let us",
    "i'm": "i am",
    "we're": "we are",
    "they're": "they are",
    "you're": "you are",
    "don't": "do not",
    "doesn't": "does not",
    "can't": "can not",
    "won't": "will not",
    "isn't": "is not",
    "aren't": "are not",
    "we'll": "we will",
    "i'll": "i will",
    "i'd": "i would",
    "we've": "we have",
}

HYPHEN_WORDS = _words("u-turn t-shirt x-ray")

# Multi-word phrases joined into one token (longest match first). The value is the token.
PHRASES: dict[str, str] = {
    # spatial prepositions
    "in front of": "in_front_of",
    "in back of": "in_back_of",
    "to the left of": "left_of",
    "to the right of": "right_of",
    "on the left of": "left_of",
    "on the right of": "right_of",
    "on the left side of": "left_of",
    "on the right side of": "right_of",
    "left of": "left_of",
    "right of": "right_of",
    "next to": "next_to",
    "close to": "close_to",
    "closer to": "close_to",
    "near to": "near",
    "ahead of": "ahead_of",
    "across from": "across_from",
    "opposite to": "opposite",
    "opposite of": "opposite",
    "adjacent to": "adjacent_to",
    "parallel to": "parallel_to",
    "in between": "between",
    "on top of": "on_top_of",
    "out of": "out_of",
    # bare directions
    "in front": "in_front",
    "up front": "in_front",
    "up ahead": "ahead",
    "straight ahead": "ahead",
    "over there": "over_there",
    "out there": "over_there",
    "right there": "over_there",
    "in the distance": "in_the_distance",
    "far away": "far_away",
    "far off": "far_away",
    # ego
    "our car": "ego_car",
    "my car": "ego_car",
    "our vehicle": "ego_car",
    "my vehicle": "ego_car",
    # objects, landmarks, layout
    "traffic cone": "traffic_cone",
    "traffic cones": "traffic_cone",
    "fire truck": "fire_truck",
    "fire engine": "fire_truck",
    "police car": "police_car",
    "police officer": "police_officer",
    "police man": "policeman",
    "garbage can": "garbage_can",
    "garbage cans": "garbage_can",
    "trash can": "garbage_can",
    "trash cans": "garbage_can",
    "trash bin": "garbage_can",
    "garbage bin": "garbage_can",
    "recycling bin": "garbage_can",
    "pickup truck": "pickup_truck",
    "pick up truck": "pickup_truck",
    "pick-up truck": "pickup_truck",
    "semi truck": "semi_truck",
    "tow truck": "tow_truck",
    "delivery truck": "delivery_truck",
    "garbage truck": "garbage_truck",
    "dump truck": "dump_truck",
    "cement truck": "cement_truck",
    "school bus": "school_bus",
    "city bus": "city_bus",
    "construction worker": "construction_worker",
    "construction vehicle": "construction_vehicle",
    "golf cart": "golf_cart",
    "bus stop": "bus_stop",
    "traffic light": "traffic_light",
    "traffic lights": "traffic_light",
    "stop sign": "stop_sign",
    "street light": "street_light",
    "street lamp": "street_light",
    "fire hydrant": "hydrant",
    "gas station": "gas_station",
    "parking lot": "parking_lot",
    "parking spot": "parking_spot",
    "parking space": "parking_spot",
    "parking place": "parking_spot",
    "parking garage": "parking_lot",
    "parking area": "parking_lot",
    "bike lane": "bike_lane",
    "side walk": "sidewalk",
    "zebra crossing": "crosswalk",
    "pedestrian crossing": "crosswalk",
    "light colored": "light_colored",
    "light coloured": "light_colored",
    "dark colored": "dark_colored",
    "dark coloured": "dark_colored",
    "about to": "about_to",
    "t-shirt": "shirt",
    "t shirt": "shirt",
}

DETERMINERS = _words(
    "the a an that this those these my our your his her their its some another any each every all both same such"
)
RELATIVES = _words("that who which whose")
COPULAS = _words("is are was were be been being am")
SKIP_IN_CHAIN = _words(
    "currently just still now already also slowly quickly right all there here directly immediately exactly"
)
PRONOUN_SUBJECTS = _words("he she they it")
PRONOUN_OBJECTS = _words("him her them it")
EGO_WORDS = _words("us we me i ourselves myself ego ego_car")
EGO_POSSESSIVES = _words("our my")
EGO_VERBS = _words(
    "park pull stop move drive turn bring steer reverse back slow speed get put take position place leave keep"
)
VOCATIVES = _words("hi hey hello ok okay")
# Driving-verb + "the car"/"the vehicle" is the ego vehicle only for these nouns.
EGO_NOUNS = _words("car vehicle")

OBJECT_NOUNS = _words(
    # vehicles
    "car cars vehicle vehicles truck trucks van vans bus buses suv suvs taxi taxis cab cabs jeep jeeps sedan "
    "sedans hatchback hatchbacks minivan minivans pickup pickups pickup_truck semi semis semi_truck lorry "
    "lorries trailer trailers caravan caravans camper campers rv ambulance ambulances fire_truck police_car "
    "cruiser tow_truck delivery_truck garbage_truck dump_truck cement_truck school_bus city_bus coach "
    "minibus tram convertible coupe wagon limo limousine automobile construction_vehicle tractor tractors "
    "excavator excavators bulldozer crane cranes forklift digger golf_cart cart carts motorcycle "
    "motorcycles motorbike motorbikes bike bikes bicycle bicycles scooter scooters moped mopeds "
    "wheelchair stroller strollers pram "
    # people
    "person persons people man men woman women guy guys lady ladies girl girls boy boys kid kids child "
    "children pedestrian pedestrians adult adults cyclist cyclists bicyclist biker bikers motorcyclist "
    "rider riders worker workers construction_worker police_officer officer officers policeman cop cops "
    "friend friends son daughter wife husband brother sister mom mum dad mother father colleague "
    "colleagues buddy family individual someone somebody gentleman gentlemen jogger joggers runner "
    "runners walker walkers driver drivers passenger passengers couple group crowd student students "
    "teenager teenagers baby mate classmate neighbour neighbor "
    # things on the road
    "traffic_cone cone cones barrier barriers barricade barricades bollard bollards debris garbage_can "
    "bin bins dumpster dumpsters rack racks bench benches dog dogs animal animals cat cats horse horses "
    "box boxes object objects thing"
)
PERSON_NOUNS = _words(
    "person persons people man men woman women guy guys lady ladies girl girls boy boys kid kids child "
    "children pedestrian pedestrians adult adults cyclist cyclists bicyclist biker bikers motorcyclist rider "
    "riders worker workers construction_worker police_officer officer officers policeman cop cops friend "
    "friends son daughter wife husband brother sister mom mum dad mother father colleague colleagues buddy "
    "family individual someone somebody gentleman gentlemen jogger joggers runner runners walker walkers "
    "driver drivers passenger passengers couple group crowd student students teenager teenagers baby mate "
    "classmate neighbour neighbor"
)
# The road and the scene's layout: an anchor here makes a phrase spatial, not relational.
LAYOUT_WORDS = _words(
    "road roads street streets lane lanes sidewalk sidewalks pavement curb curbs kerb crosswalk crosswalks "
    "intersection intersections junction crossroad crossroads corner corners side sides shoulder "
    "middle center centre front back rear left right distance area way path highway freeway motorway "
    "ramp roundabout driveway driveways alley parking_lot parking_spot spot spots space spaces lot place "
    "direction traffic edge median bend turn entrance exit block end top bottom view ground roadside "
    "bike_lane tunnel bridge line lines row queue north south east west opposite far near here there"
)
# Objects that are not referents in Talk2Car but are another object when used as an anchor.
LANDMARK_WORDS = _words(
    "building buildings house houses store stores shop shops tree trees pole poles post posts sign signs "
    "stop_sign traffic_light light lights signal signals street_light hydrant wall walls fence fences "
    "bus_stop station gas_station restaurant hotel church school gate gates tent booth kiosk container "
    "containers pillar column statue fountain door garage window"
)
CLOTHING_WORDS = _words(
    "shirt shirts jacket jackets coat coats dress dresses hat hats cap caps helmet helmets vest vests uniform "
    "uniforms clothes clothing outfit pants trousers jeans shorts skirt hoodie sweater top shoes boots "
    "scarf suit backpack bag bags purse umbrella glasses sunglasses mask hair beard jumper hood"
)
# Carried or ridden things that belong to the referent after in/on/with ("a man in a wheelchair").
ACCESSORY_WORDS = _words(
    "wheelchair bike bicycle motorbike motorcycle scooter skateboard stroller pram suitcase luggage cart "
    "phone bag backpack umbrella"
)
TIME_WORDS = _words("moment minute minutes second seconds time while hurry bit meantime")

COLORS = _words(
    "white black red blue silver grey gray green yellow orange brown purple pink beige gold golden tan "
    "maroon navy cream bronze teal turquoise violet dark light_colored dark_colored colorful colourful "
    "whitish blackish reddish bluish greenish"
)
ORDINALS = _words(
    "first second third fourth fifth sixth 1st 2nd 3rd 4th 5th last next final middle closest nearest "
    "furthest farthest biggest largest smallest tallest shortest longest leftmost rightmost frontmost "
    "foremost closer nearer further farther bigger larger smaller taller"
)
SPATIAL_ADJECTIVES = _words("left right front rear far near nearby opposite leftmost rightmost frontmost")
DIRECTIONS = _words("ahead in_front over_there in_the_distance far_away nearby behind")
# Prepositions that locate the referent (the anchor decides spatial vs relational).
SPATIAL_PREPS = _words(
    "in_front_of in_back_of behind beside besides next_to near close_to by ahead_of across across_from "
    "opposite between among amongst alongside along past beyond after before toward towards at on in from "
    "around outside inside under underneath beneath below above over against adjacent_to parallel_to "
    "left_of right_of on_top_of up down within into onto through to out_of facing"
)
# Weak prepositions count only with a layout/direction/object anchor, never with a time word.
WEAK_PREPS = _words("in on at to from up down over into onto through out_of within")
APPEARANCE_PREPS = _words("in on with wearing dressed")

ACTIONS = _words(
    "parked parking waiting walking turning driving crossing standing coming stopping stopped moving "
    "sitting running riding pulling passing changing approaching reversing backing leaving loading "
    "unloading talking carrying pushing holding waving jogging merging speeding overtaking idling exiting "
    "entering heading going travelling traveling cycling biking braking signaling signalling indicating "
    "blocking looking queuing queueing yielding following leading making trying getting pulled stationed "
    "stalled double_parked oncoming stationary idle accelerating slowing honking playing working "
    "repairing fixing cleaning delivering dropping picking boarding sleeping smoking staring reading "
    "dancing hitchhiking hailing flagging gesturing pointing laughing eating drinking texting calling "
    "arriving departing creeping rolling swerving backed broken"
    # third-person forms, used after a relative pronoun ("the car that turns")
    " parks waits walks turns drives crosses stands comes stops moves sits runs rides pulls passes changes "
    "approaches reverses backs leaves loads unloads talks carries pushes holds waves jogs merges speeds "
    "overtakes idles exits enters heads goes travels cycles brakes signals indicates blocks yields "
    "follows leads makes tries gets"
    # past forms, after a relative pronoun ("the car that just passed")
    " passed turned crossed came went drove walked ran rode merged overtook"
)
# Participle adjectives that may stand before the noun ("the parked car").
ACTION_ADJECTIVES = _words(
    "parked moving oncoming stopped waiting stationary idle idling turning approaching passing speeding "
    "reversing walking running crossing standing sitting double_parked stalled broken incoming"
)
# After an action word these particles belong to it ("backing up", "turning left").
ACTION_PARTICLES = _words("up down out in over away off back left right around forward straight")
SIZE_ADJECTIVES = _words("big small large little tall short long huge tiny giant old new other same")
NUMBERS = _words("two three four five six several many few both one")

_NP_MODIFIERS = SPATIAL_ADJECTIVES | _words("middle back")
_NOUNS = OBJECT_NOUNS | LAYOUT_WORDS | LANDMARK_WORDS | CLOTHING_WORDS | ACCESSORY_WORDS
_TOKEN = re.compile(r"[a-z0-9]+(?:['’-][a-z0-9]+)*|[.!?;:,]")
_BOUNDARY = frozenset(".!?;:")
_MAX_PHRASE = max(len(p.split()) for p in PHRASES)
# first word of each multi-word phrase -> the longest phrase it starts (the only joins worth trying)
_PHRASE_STARTS: dict[str, int] = {}
for _phrase in PHRASES:
    _first, *_rest = _phrase.split()
    if _rest:
        _PHRASE_STARTS[_first] = max(_PHRASE_STARTS.get(_first, 0), len(_rest) + 1)


def _token_parts(token: str) -> tuple[str, ...]:
    """One regex token's words: contractions expanded, a possessive 's dropped, other
    apostrophes removed, a hyphenated word split unless it is a known word or phrase."""
    if token in CONTRACTIONS:
        return tuple(CONTRACTIONS[token].split())
    if token.endswith("'s"):
        token = token[:-2]
    elif "'" in token:
        token = token.replace("'", "")
    if "-" in token and token not in HYPHEN_WORDS and token not in PHRASES:
        return tuple(part for part in token.split("-") if part)
    return (token,)


_TOKEN_PARTS: dict[str, tuple[str, ...]] = {}  # (a cache: the same few thousand tokens recur)
_TOKEN_PARTS_MAX = 100_000


def tokenize(text: str) -> list[str]:
    """Lower-cased word tokens with contractions expanded and :data:`PHRASES` joined."""
    raw: list[str] = []
    cache = _TOKEN_PARTS
    for token in _TOKEN.findall(text.lower().replace("’", "'")):
        parts = cache.get(token)
        if parts is None:
            parts = _token_parts(token)
            if len(cache) < _TOKEN_PARTS_MAX:
                cache[token] = parts
        raw += parts
    out: list[str] = []
    i, n = 0, len(raw)
    while i < n:
        word = raw[i]
        longest = _PHRASE_STARTS.get(word)  # (most words start no phrase: no join is tried for them)
        found = _phrase_at(raw, i, longest) if longest else None
        if found is None:
            out.append(PHRASES.get(word, word))
            i += 1
        else:
            out.append(found[0])
            i += found[1]
    return out


def _phrase_at(raw: list[str], i: int, longest: int) -> tuple[str, int] | None:
    """The joined form and the length of the longest phrase of :data:`PHRASES` (at most
    ``longest`` words) that starts at ``raw[i]``, or None."""
    for size in range(min(longest, len(raw) - i), 1, -1):
        phrase = " ".join(raw[i : i + size])
        if phrase in PHRASES:
            return PHRASES[phrase], size
    return None


class _Parse:
    """One expression's tokens and the tags found on its referent."""

    def __init__(self, tokens: list[str]) -> None:
        self.t = tokens
        self.n = len(tokens)
        self.tags: set[str] = set()

    def at(self, i: int) -> str:
        return self.t[i] if 0 <= i < self.n else ""

    # ---- mentions -------------------------------------------------------------------------

    def is_ego_mention(self, i: int) -> bool:
        """'the car' right after a driving verb ("park the car behind ...") is our own car."""
        if self.at(i - 1) in VOCATIVES:
            return True  # "hi car, ...": the expression talks to our car
        if self.t[i] not in EGO_NOUNS:
            return False
        j = i - 1
        if self.at(j) in ("the", "this", "our", "my"):
            j -= 1
        return self.at(j) in EGO_VERBS

    def is_one_mention(self, i: int) -> bool:
        """'one' used as a noun: after a determiner or an adjective ("the one", "the white one")."""
        if self.t[i] != "one":
            return False
        prev = self.at(i - 1)
        return (
            prev in DETERMINERS
            or prev in COLORS
            or prev in ORDINALS
            or prev in SIZE_ADJECTIVES
            or (prev in SPATIAL_ADJECTIVES)
        )

    def mentions(self) -> list[int]:
        found = []
        for i, token in enumerate(self.t):
            if token in OBJECT_NOUNS and not self.is_ego_mention(i):
                # a noun directly followed by another object noun is a modifier ("police car", "bus driver")
                if self.at(i + 1) in OBJECT_NOUNS:
                    continue
                found.append(i)
            elif token == "one" and self.is_one_mention(i):
                found.append(i)
        return found

    # ---- noun phrases ---------------------------------------------------------------------

    def premodifiers(self, head: int) -> None:
        """Tags from the adjectives before the referent's head noun."""
        j = head - 1
        steps = 0
        while j >= 0 and steps < 6:
            token = self.t[j]
            if token in DETERMINERS or token in _BOUNDARY or token == ",":
                break
            if token in COLORS:
                self.tags.add("color")
            elif token in ORDINALS:
                self.tags.add("ordinal")
                if token in SPATIAL_ADJECTIVES:
                    self.tags.add("spatial")
            elif token in SPATIAL_ADJECTIVES:
                self.tags.add("spatial")
            elif token in ACTION_ADJECTIVES:
                self.tags.add("action")
            elif token in OBJECT_NOUNS or token in SIZE_ADJECTIVES or token in NUMBERS or token == "colored":
                pass
            else:
                break
            j -= 1
            steps += 1

    def anchor(self, i: int) -> tuple[str, int]:
        """Classify the noun phrase starting at ``i`` (after a preposition).

        Returns (kind, end) with kind one of ego, layout, object, appearance, color, time,
        none and ``end`` the index after the phrase.
        """
        j = i
        kind = "none"
        steps = 0
        while j < self.n and steps < 8:
            token = self.t[j]
            if token in _BOUNDARY or token == "," or token == "and":
                break
            if token in EGO_POSSESSIVES:
                # "our right", "our lane": relative to us
                nxt = self.at(j + 1)
                if nxt in LAYOUT_WORDS or nxt in SPATIAL_ADJECTIVES or nxt in ("own",):
                    kind = "ego"
                    j += 2
                    if self.at(j) in LAYOUT_WORDS:
                        j += 1
                    break
                j += 1
                steps += 1
                continue
            if token in DETERMINERS or token in NUMBERS or token in SIZE_ADJECTIVES or token in ORDINALS:
                j += 1
                steps += 1
                continue
            if token in _NP_MODIFIERS and self.is_noun(j + 1):
                j += 1  # "the left lane", "the front car": the noun after decides
                steps += 1
                continue
            if token in COLORS:
                # "in red": a colour as the head of the phrase
                if self.at(j + 1) in _BOUNDARY or self.at(j + 1) in ("", ",", "and") or self.at(j + 1) in SPATIAL_PREPS:
                    kind = "color"
                    j += 1
                    break
                j += 1
                steps += 1
                continue
            if token in EGO_WORDS:
                kind = "ego"
            elif token in CLOTHING_WORDS or token in ACCESSORY_WORDS:
                kind = "appearance"
            elif token in TIME_WORDS:
                kind = "time"
            elif token in OBJECT_NOUNS or token in LANDMARK_WORDS or token in PRONOUN_OBJECTS:
                kind = "object"
            elif token in LAYOUT_WORDS or token in SPATIAL_ADJECTIVES:
                kind = "layout"
                # "the other side of the road", "the back of the truck": the noun after "of" decides
                if self.at(j + 1) == "of" and token not in ("left", "right"):
                    inner, end = self.anchor(j + 2)
                    if inner in ("object", "ego"):
                        return inner, end
                    return "layout", max(end, j + 1)
            elif token in SPATIAL_PREPS or token in COPULAS or token in RELATIVES or token in ACTIONS:
                break
            else:
                kind = "object"  # any other noun is taken as a thing
            j += 1
            # a compound noun ("the bus stop sign", "a parking lot entrance")
            while self.at(j) in OBJECT_NOUNS or self.at(j) in LANDMARK_WORDS:
                j += 1
            break
        return kind, j

    def spatial_phrase(self, prep: str, i: int) -> int:
        """Tag the phrase ``prep`` + anchor starting at ``i``; return the index after it."""
        kind, end = self.anchor(i)
        if prep == "between" and self.at(end) == "and":
            second, end2 = self.anchor(end + 1)
            if second == "object":
                kind = "object"
            end = end2
        if prep in APPEARANCE_PREPS and kind in ("appearance", "color"):
            self.colors_in(i, end)
            if kind == "color":
                self.tags.add("color")
            return end
        if prep == "with":
            if kind == "object":
                self.tags.add("relational")
            return end
        if kind == "time" or kind == "appearance" or kind == "color":
            return end
        if kind == "none":
            if prep in WEAK_PREPS:
                return end
            self.tags.add("spatial")  # "the car behind", "the one before"
            return end
        if kind in ("ego", "layout"):
            self.tags.add("spatial")
        elif kind == "object":
            if prep == "to":
                return end
            self.tags.add("relational")
        return end

    def colors_in(self, start: int, end: int) -> None:
        if any(self.t[k] in COLORS for k in range(start, min(end, self.n))):
            self.tags.add("color")

    # ---- the chain after the referent -----------------------------------------------------

    def chain(self, i: int) -> None:
        """Read the modifiers after the referent's head noun, starting at ``i``."""
        guard = 0
        while i < self.n and guard < 40:
            guard += 1
            token = self.t[i]
            nxt = self.at(i + 1)
            if token in _BOUNDARY:
                return
            if token in (",", "and"):
                if nxt in RELATIVES or nxt in ACTIONS or nxt in COPULAS or nxt in ("wearing", "dressed", "with"):
                    i += 1
                    continue
                if token == "," and nxt in DETERMINERS and self.at(i + 2) == "one":
                    return  # "..., the one on the right": read as its own mention
                return
            if token in RELATIVES or token in COPULAS or token in SKIP_IN_CHAIN:
                if token in COPULAS and nxt in COLORS:
                    self.tags.add("color")
                    i += 2
                    continue
                if token == "there" and nxt in COPULAS:
                    return  # "... there is ...": a new clause
                if token == "there" or token == "here":
                    self.tags.add("spatial")  # "the man there"
                i += 1
                continue
            if token in DIRECTIONS and not (token in SPATIAL_PREPS and self.starts_phrase(i + 1)):
                self.tags.add("spatial")  # "the car ahead", "the truck behind"
                i += 1
                continue
            if token in ORDINALS:
                self.tags.add("ordinal")
                i += 1
                if self.at(i) in ("to", "from"):
                    kind, i = self.anchor(i + 1)
                    if kind == "object":
                        self.tags.add("relational")
                elif self.at(i) == "of":
                    _, i = self.anchor(i + 1)
                continue
            if token == "about_to":
                self.tags.add("action")
                return
            if token in ACTIONS:
                self.tags.add("action")
                i += 1
                # particles of the action ("backing up", "turning left"), unless they open a phrase ("up the road")
                while self.at(i) in ACTION_PARTICLES and not (
                    self.at(i) in SPATIAL_PREPS and self.starts_phrase(i + 1)
                ):
                    i += 1
                # the action's object ("crossing the street", "walking his dog") is not a modifier
                if self.at(i) not in SPATIAL_PREPS and (
                    self.at(i) in DETERMINERS or self.at(i) in OBJECT_NOUNS or self.at(i) in LAYOUT_WORDS
                ):
                    _, i = self.anchor(i)
                continue
            if token in ("wearing", "dressed"):
                kind, end = self.anchor(i + 1 if nxt != "in" else i + 2)
                self.colors_in(i, end)
                if kind == "color":
                    self.tags.add("color")
                i = end
                continue
            if token == "to" and not self.starts_phrase(i + 1):
                return  # "to" + a verb ("allow the cyclist to proceed"): a new clause
            if token in SPATIAL_PREPS or token == "with":
                i = self.spatial_phrase(token, i + 1)
                continue
            if token in ("left", "right") and nxt in _BOUNDARY | {"", ","}:
                return  # "the car turned left" / a manoeuvre: not a modifier
            return

    def fronted(self, referent: int) -> None:
        """'on the left there is a man': a clause-initial spatial phrase before the referent."""
        start = referent
        while start > 0 and self.t[start - 1] not in _BOUNDARY:
            start -= 1
        token = self.at(start)
        if token in DIRECTIONS and self.at(start + 1) in COPULAS | {"there", "is"}:
            self.tags.add("spatial")
            return
        if token not in SPATIAL_PREPS:
            return
        kind, end = self.anchor(start + 1)
        if (
            end < referent
            and self.at(end) in COPULAS | {"there"}
            and not any(self.is_mention_token(k) for k in range(end, referent))
        ):
            if kind in ("ego", "layout"):
                self.tags.add("spatial")
            elif kind == "object":
                self.tags.add("relational")

    def is_noun(self, k: int) -> bool:
        token = self.at(k)
        return token in _NOUNS

    def starts_phrase(self, k: int) -> bool:
        """True when a noun phrase starts at ``k`` (a determiner, a possessive or a noun)."""
        token = self.at(k)
        return token in DETERMINERS or token in EGO_WORDS or token in _NOUNS

    def is_mention_token(self, k: int) -> bool:
        return self.t[k] in OBJECT_NOUNS or self.is_one_mention(k)

    def first_pronoun(self) -> int | None:
        """Without a noun mention, a pronoun subject with a copula/action stands for the referent."""
        found = self.coreferent_pronouns(-1)
        return found[0] if found else None

    def coreferent_pronouns(self, after: int) -> list[int]:
        """Pronouns after the referent followed by a copula or an action ("he is on the left")."""
        found = []
        for k in range(after + 1, self.n):
            if self.t[k] in PRONOUN_SUBJECTS and (self.at(k + 1) in COPULAS or self.at(k + 1) in ACTIONS):
                found.append(k)
        return found


@lru_cache(maxsize=65536)
def _tags_cached(text: str) -> tuple[str, ...]:
    parse = _Parse(tokenize(text))
    mentions = parse.mentions()
    if mentions:
        referent = mentions[0]
        parse.premodifiers(referent)
        parse.chain(referent + 1)
        parse.fronted(referent)
        for later in mentions[1:]:
            if parse.t[later] == "one":
                parse.premodifiers(later)
                parse.chain(later + 1)
        for pronoun in parse.coreferent_pronouns(referent):
            parse.chain(pronoun + 1)
    else:
        pronoun = parse.first_pronoun()
        if pronoun is not None:  # "i need to pick up james. he is on the left."
            parse.chain(pronoun + 1)
    tags = [tag for tag in TAGS if tag in parse.tags]
    return tuple(tags) if tags else ("category-only",)


def expression_tags(text: str | None) -> list[str]:
    """The expression-type tags of one referring expression (see the module docstring)."""
    if not text:
        return ["category-only"]
    return list(_tags_cached(text))


def tags_for(texts: Iterable[str | None]) -> list[list[str]]:
    """Tags for many expressions; each distinct text is parsed once."""
    cache: dict[str | None, list[str]] = {}
    out = []
    for text in texts:
        tags = cache.get(text)
        if tags is None:
            tags = cache[text] = expression_tags(text)
        out.append(tags)
    return out


def explain(text: str) -> dict[str, object]:
    """The tokens, the mentions, the referent and the tags of ``text`` (for debugging rules)."""
    parse = _Parse(tokenize(text))
    mentions = parse.mentions()
    return {
        "tokens": parse.t,
        "mentions": [parse.t[m] for m in mentions],
        "referent": parse.t[mentions[0]] if mentions else None,
        "tags": expression_tags(text),
        "version": TAXONOMY_VERSION,
    }


def word_lists() -> dict[str, Sequence[str]]:
    """Every word list of the taxonomy, sorted (the documentation is generated from this)."""
    return {
        "COLORS": sorted(COLORS),
        "ORDINALS": sorted(ORDINALS),
        "ACTIONS": sorted(ACTIONS),
        "ACTION_ADJECTIVES": sorted(ACTION_ADJECTIVES),
        "SPATIAL_ADJECTIVES": sorted(SPATIAL_ADJECTIVES),
        "DIRECTIONS": sorted(DIRECTIONS),
        "SPATIAL_PREPS": sorted(SPATIAL_PREPS),
        "WEAK_PREPS": sorted(WEAK_PREPS),
        "OBJECT_NOUNS": sorted(OBJECT_NOUNS),
        "LAYOUT_WORDS": sorted(LAYOUT_WORDS),
        "LANDMARK_WORDS": sorted(LANDMARK_WORDS),
        "CLOTHING_WORDS": sorted(CLOTHING_WORDS),
        "ACCESSORY_WORDS": sorted(ACCESSORY_WORDS),
        "TIME_WORDS": sorted(TIME_WORDS),
        "EGO_WORDS": sorted(EGO_WORDS),
        "EGO_VERBS": sorted(EGO_VERBS),
        "PHRASES": sorted(f"{k} -> {v}" for k, v in PHRASES.items()),
    }
