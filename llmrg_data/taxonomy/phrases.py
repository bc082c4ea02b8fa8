"""Noun phrases after a preposition, for the taxonomy's rules: what the anchor is, what it tags.

    reader.anchor(i)                 # ("layout", end): "the left lane" starting at token i
    reader.spatial_phrase("behind", i)   # tags "relational" for "behind the truck", returns the end

The base of :class:`llmrg_data.taxonomy.rules.Parse`; every word comes from the vocabulary.
"""

from __future__ import annotations

from llmrg_data.taxonomy.vocabulary import BOUNDARY, Vocabulary


class PhraseReader:
    """One expression's tokens, the vocabulary and the tags found so far."""

    def __init__(self, tokens: list[str], v: Vocabulary) -> None:
        self.v = v
        self.t = tokens
        self.n = len(tokens)
        self.tags: set[str] = set()
        self.r = v.rules

    def at(self, i: int) -> str:
        return self.t[i] if 0 <= i < self.n else ""

    # ---- mentions -------------------------------------------------------------------------

    def anchor(self, i: int) -> tuple[str, int]:
        """Classify the noun phrase starting at ``i`` (after a preposition).

        Returns (kind, end) with kind one of ego, layout, object, appearance, color, time,
        none and ``end`` the index after the phrase.
        """
        v = self.v
        j = i
        kind = "none"
        steps = 0
        while j < self.n and steps < 8:
            token = self.t[j]
            if token in BOUNDARY or token == "," or token == "and":
                break
            if token in v.ego_possessives:
                # "our right", "our lane": relative to us
                nxt = self.at(j + 1)
                if nxt in v.layout_words or nxt in v.spatial_adjectives or nxt in ("own",):
                    kind = "ego"
                    j += 2
                    if self.at(j) in v.layout_words:
                        j += 1
                    break
                j += 1
                steps += 1
                continue
            of_head = "of-phrases" in self.r and self.at(j + 1) == "of"
            if of_head and token in v.group_nouns:
                return "group", self.group_end(j + 2)  # "that line of cars": the referent's own group
            if (
                token in v.determiners
                or token in v.numbers
                or token in v.size_adjectives
                or (token in v.ordinals and not of_head)  # "the middle of the road": a place
            ):
                j += 1
                steps += 1
                continue
            if token in v.np_modifiers and self.is_noun(j + 1):
                j += 1  # "the left lane", "the front car": the noun after decides
                steps += 1
                continue
            if token in v.colors:
                # "in red": a colour as the head of the phrase
                after = self.at(j + 1)
                if (
                    after in BOUNDARY
                    or after in ("", ",", "and")
                    or after in v.spatial_preps
                    or ("adjective-forms" in self.r and (after in v.actions or after in v.relatives))
                ):
                    kind = "color"
                    j += 1
                    break
                j += 1
                steps += 1
                continue
            if token in v.ego_words:
                kind = "ego"
            elif token in v.clothing_words or token in v.accessory_words:
                kind = "appearance"
            elif token in v.time_words:
                kind = "time"
            elif token in v.object_nouns or token in v.landmark_words or token in v.pronoun_objects:
                kind = "object"
            elif token in v.layout_words or token in v.spatial_adjectives:
                kind = "layout"
                # "the other side of the road", "the back of the truck": the noun after "of" decides
                if self.at(j + 1) == "of" and token not in ("left", "right"):
                    inner, end = self.anchor(j + 2)
                    if inner in ("object", "ego"):
                        return inner, end
                    return "layout", max(end, j + 1)
            elif token in v.spatial_preps or token in v.copulas or token in v.relatives or token in v.actions:
                break
            else:
                kind = "object"  # any other noun is taken as a thing
            j += 1
            # a compound noun ("the bus stop sign", "a parking lot entrance")
            while self.at(j) in v.object_nouns or self.at(j) in v.landmark_words:
                j += 1
            break
        return kind, j

    def spatial_phrase(self, prep: str, i: int) -> int:
        """Tag the phrase ``prep`` + anchor starting at ``i``; return the index after it."""
        v = self.v
        kind, end = self.anchor(i)
        if prep == "between" and self.at(end) == "and":
            second, end2 = self.anchor(end + 1)
            if second == "object":
                kind = "object"
            end = end2
        if prep in ("with", "has", "have") and any(self.t[k] in v.part_words for k in range(i, min(end, self.n))):
            return end  # "with its hazard lights on": a part of the referent (has-objects vocabularies)
        if prep in ("has", "have"):
            if kind == "object" and any(self.t[k] in v.object_nouns for k in range(i, min(end, self.n))):
                self.tags.add("relational")  # "the car that has no cars behind it"
            return end
        if prep in v.appearance_preps and kind in ("appearance", "color"):
            self.colors_in(i, end)
            if kind == "color":
                self.tags.add("color")
            return end
        if prep == "with":
            if kind == "object":
                self.tags.add("relational")
            return end
        if "temporal-clauses" in self.r and prep in ("after", "before", "until") and kind == "object":
            nxt = self.at(end)
            if nxt in v.copulas or nxt in v.modals or nxt in v.actions:
                return end  # "after the gold car has moved": when, not where
        if kind == "appearance" and "appearance-preps" in self.r and prep not in v.appearance_preps:
            kind = "object"  # "behind that other motorcycle": a thing, not the referent's look
        if kind == "time" or kind == "appearance" or kind == "color":
            return end
        if kind == "none":
            if prep in v.weak_preps:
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
        if any(self.t[k] in self.v.colors for k in range(start, min(end, self.n))):
            self.tags.add("color")

    # ---- the chain after the referent -----------------------------------------------------

    def group_end(self, j: int) -> int:
        """The index after the noun phrase of a group ("of parked cars"), from ``j``."""
        v = self.v
        while self.at(j) in v.determiners or self.at(j) in v.colors or self.at(j) in v.action_adjectives:
            j += 1
        return j + 1 if self.is_noun(j) else j

    def is_noun(self, k: int) -> bool:
        token = self.at(k)
        return token in self.v.nouns

    def starts_phrase(self, k: int) -> bool:
        """True when a noun phrase starts at ``k`` (a determiner, a possessive or a noun)."""
        v = self.v
        token = self.at(k)
        if "has-objects" in self.r and token in v.pronoun_objects:
            return True  # "no cars behind it": a phrase, not a bare direction
        return token in v.determiners or token in v.ego_words or token in v.nouns
