"""The rules of the expression-type taxonomy: find the referent, read its modifiers, tag them.

    tag_tokens(tokenize(text, vocabulary), vocabulary)   # ("color", "spatial")

:mod:`~llmrg_data.taxonomy.tagger` holds the public functions and
:mod:`~llmrg_data.taxonomy.vocabulary` the vocabularies; this module holds only the reading of one
tokenised expression. Every word comes from the vocabulary; rules that later vocabularies switch
on (``vocabulary.rules``, names in :data:`llmrg_data.taxonomy.vocabulary.RULES`) are marked where they act, so a vocabulary without them reads exactly as taxonomy 1.0 did.
docs/scoring.md describes the rules in prose.
"""

from __future__ import annotations

from llmrg_data.taxonomy.phrases import PhraseReader
from llmrg_data.taxonomy.vocabulary import BOUNDARY, TAGS, Vocabulary


class Parse(PhraseReader):
    """One expression's tokens and the tags found on its referent."""

    def is_ego_mention(self, i: int) -> bool:
        """'the car' right after a driving verb ("park the car behind ...") is our own car."""
        v = self.v
        if self.at(i - 1) in v.vocatives:
            return True  # "hi car, ...": the expression talks to our car
        if self.t[i] not in v.ego_nouns:
            return False
        j = i - 1
        if self.at(j) in ("the", "this", "our", "my"):
            j -= 1
        return self.at(j) in v.ego_verbs

    def is_one_mention(self, i: int) -> bool:
        """'one' used as a noun: after a determiner or an adjective ("the one", "the white one")."""
        v = self.v
        if self.t[i] != "one":
            return False
        prev = self.at(i - 1)
        return (
            prev in v.determiners
            or prev in v.colors
            or prev in v.ordinals
            or prev in v.size_adjectives
            or (prev in v.spatial_adjectives)
        )

    def mentions(self) -> list[int]:
        v = self.v
        found = []
        for i, token in enumerate(self.t):
            if token in v.object_nouns and not self.is_ego_mention(i):
                # a noun directly followed by another object noun is a modifier ("police car", "bus driver")
                if self.at(i + 1) in v.object_nouns:
                    continue
                if "of-phrases" in self.r and token in v.group_nouns and self.at(i + 1) == "of":
                    continue  # "a group of cars": the cars
                found.append(i)
            elif token == "one" and self.is_one_mention(i):
                found.append(i)
        return found

    # ---- noun phrases ---------------------------------------------------------------------

    def premodifiers(self, head: int) -> None:
        """Tags from the adjectives before the referent's head noun."""
        v = self.v
        j = head - 1
        if "of-phrases" in self.r and self.at(j) == "of" and self.at(j - 1) in v.group_nouns:
            j -= 2  # "the next set of garbage cans": the group's adjectives are the referent's
        steps = 0
        while j >= 0 and steps < 6:
            token = self.t[j]
            if token == "," and "adjective-forms" in self.r and self.at(j - 1) in v.colors:
                j -= 1  # "the white, work truck"
                continue
            if token in v.determiners or token in BOUNDARY or token == ",":
                break
            if token in v.colors:
                self.tags.add("color")
            elif token in v.ordinals:
                self.tags.add("ordinal")
                if token in v.spatial_adjectives:
                    self.tags.add("spatial")
            elif token in v.spatial_adjectives:
                self.tags.add("spatial")
            elif token in v.action_adjectives:
                self.tags.add("action")
            elif (
                token in v.object_nouns
                or token in v.size_adjectives
                or token in v.numbers
                or token in v.material_words
                or token == "colored"
            ):
                pass
            else:
                break
            j -= 1
            steps += 1

    def chain(self, i: int) -> None:
        """Read the modifiers after the referent's head noun, starting at ``i``."""
        v = self.v
        let = "waited-actions" in self.r and self.let_before(i - 1)
        guard = 0
        while i < self.n and guard < 40:
            guard += 1
            token = self.t[i]
            nxt = self.at(i + 1)
            if token in BOUNDARY:
                return
            if token in (",", "and"):
                if nxt in v.relatives or nxt in v.actions or nxt in v.copulas or nxt in ("wearing", "dressed", "with"):
                    i += 1
                    continue
                if token == "," and nxt in v.determiners and self.at(i + 2) == "one":
                    return  # "..., the one on the right": read as its own mention
                if token == "," and "comma-locatives" in self.r and nxt in v.spatial_preps - v.weak_preps:
                    i += 1  # "that car up on the right, close to the building"
                    continue
                return
            if "seen-clauses" in self.r and token in ("you", "we", "i"):
                k = i + 1
                while self.at(k) in v.modals:
                    k += 1
                if self.at(k) in ("see", "saw", "notice", "spot", "spotted"):
                    i = k + 1  # "the white truck you see in front of us"
                    continue
            if "waited-actions" in self.r and (token in v.modals or (let and token in v.base_actions)):
                k = i if token in v.base_actions else i + 1
                while self.at(k) in v.skip_in_chain or self.at(k) in v.modals or self.at(k) in ("be", "not"):
                    k += 1
                if self.at(k) in v.base_actions:
                    self.tags.add("action")  # "let the bike pass", "for that man to cross": the rest is its complement
                    return
                if self.at(k) in v.actions:
                    self.tags.add("action")  # "has passed", "may be backing out"
                    i = self.after_action(k + 1)
                    continue
                if token in ("has", "have"):
                    i = self.spatial_phrase(token, i + 1)
                    continue
                if token != "to":
                    i += 1  # "he would be somewhere near the trees"
                    continue
            if token in v.relatives or token in v.copulas or token in v.skip_in_chain:
                if token in v.copulas and nxt in v.colors:
                    self.tags.add("color")
                    i += 2
                    continue
                if token in v.copulas and nxt in v.determiners and "predicate-nouns" in self.r:
                    head = self.predicate_head(i + 1)
                    if head is not None:  # "he is the man near the motorcycle", "that is the closest to us"
                        self.premodifiers(head)
                        i = head + 1
                        continue
                if token == "there" and nxt in v.copulas:
                    return  # "... there is ...": a new clause
                if token == "there" or token == "here":
                    self.tags.add("spatial")  # "the man there"
                i += 1
                continue
            if token in v.directions and not (token in v.spatial_preps and self.starts_phrase(i + 1)):
                self.tags.add("spatial")  # "the car ahead", "the truck behind"
                i += 1
                continue
            if token in v.ordinals:
                self.tags.add("ordinal")
                i += 1
                if self.at(i) in ("to", "from"):
                    kind, i = self.anchor(i + 1)
                    if kind == "object":
                        self.tags.add("relational")
                    elif kind in ("ego", "layout") and "ordinal-anchors" in self.r:
                        self.tags.add("spatial")  # "closest to us", "closest to the curb"
                elif self.at(i) == "of":
                    _, i = self.anchor(i + 1)
                continue
            if token == "about_to":
                self.tags.add("action")
                return
            if token in v.actions:
                self.tags.add("action")
                i = self.after_action(i + 1)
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
            if token in v.spatial_preps or token == "with":
                i = self.spatial_phrase(token, i + 1)
                continue
            if token in ("left", "right") and nxt in BOUNDARY | {"", ","}:
                return  # "the car turned left" / a manoeuvre: not a modifier
            return

    def after_action(self, i: int) -> int:
        """The index after an action's particles, object and (motion-paths) path, from ``i``."""
        v = self.v
        # particles of the action ("backing up", "turning left"), unless they open a phrase ("up the road")
        while self.at(i) in v.action_particles and not (self.at(i) in v.spatial_preps and self.starts_phrase(i + 1)):
            i += 1
        if self.at(i) in v.path_preps and "motion-paths" in self.r:
            return self.anchor(i + 1)[1]  # "coming out of his car", "driving over the lines": its path
        if self.at(i) in ("there", "here") and "action-there" in self.r:
            self.tags.add("spatial")  # "my wife standing there"
            return i + 1
        # the action's object ("crossing the street", "walking his dog") is not a modifier
        if self.at(i) not in v.spatial_preps and (
            self.at(i) in v.determiners or self.at(i) in v.object_nouns or self.at(i) in v.layout_words
        ):
            return self.anchor(i)[1]
        return i

    def predicate_head(self, j: int) -> int | None:
        """The noun (or ordinal) of a predicate phrase starting at a determiner ``j``, or None."""
        v = self.v
        for k in range(j + 1, min(j + 5, self.n)):
            token = self.t[k]
            if token in v.object_nouns or token == "one":
                return k
            if token in v.ordinals and self.at(k + 1) in ("to", "from", "of", *BOUNDARY, ""):
                return k - 1 if k - 1 > j else None  # "the closest to us": read from the ordinal on
            if not (
                token in v.colors or token in v.size_adjectives or token in v.ordinals or token in v.spatial_adjectives
            ):
                return None
        return None

    def let_before(self, head: int) -> bool:
        """A let-verb ("let", "allow") in the referent's clause before it ("let the bike pass")."""
        k = head - 1
        while k >= 0 and self.t[k] not in BOUNDARY and self.t[k] != ",":
            if self.t[k] in self.v.let_verbs:
                return True
            k -= 1
        return False

    def fallback_head(self) -> int | None:
        """Without a known noun: the last word of the first determiner phrase ("the silver chevy malibu")."""
        v = self.v
        stop = v.spatial_preps | v.relatives | v.copulas | v.ego_words | v.actions | {",", "and"} | BOUNDARY
        if self.n > 1 and self.t[1] in v.copulas and self.t[0] not in stop and self.t[0] not in v.determiners:
            if self.t[0] not in v.nouns and self.t[0] not in v.pronoun_subjects and self.t[0] != "there":
                return 0  # "andy is at the bus stop to our right"
        for k in range(self.n):
            if self.t[k] not in v.determiners or self.t[k] in v.ego_possessives:
                continue
            j = k + 1
            while j + 1 < self.n and j - k < 4 and self.t[j + 1] not in stop:
                j += 1
            head = self.t[j] if j < self.n else ""
            if head and head not in stop and head not in v.nouns and head not in v.time_words and head != "one":
                self.colors_in(k, j)  # "the silver chevy malibu": a colour among unknown words
                return j
            return None
        return None

    def fronted(self, referent: int) -> None:
        """'on the left there is a man': a clause-initial spatial phrase before the referent."""
        v = self.v
        start = referent
        while start > 0 and self.t[start - 1] not in BOUNDARY:
            start -= 1
        token = self.at(start)
        if token in v.directions and self.at(start + 1) in v.copulas | {"there", "is"}:
            self.tags.add("spatial")
            return
        if token not in v.spatial_preps:
            return
        kind, end = self.anchor(start + 1)
        if (
            end < referent
            and self.at(end) in v.copulas | {"there"}
            and not any(self.is_mention_token(k) for k in range(end, referent))
        ):
            if kind in ("ego", "layout"):
                self.tags.add("spatial")
            elif kind == "object":
                self.tags.add("relational")

    def is_mention_token(self, k: int) -> bool:
        return self.t[k] in self.v.object_nouns or self.is_one_mention(k)

    def first_pronoun(self) -> int | None:
        """Without a noun mention, a pronoun subject with a copula/action stands for the referent."""
        found = self.coreferent_pronouns(-1)
        return found[0] if found else None

    def coreferent_pronouns(self, after: int) -> list[int]:
        """Pronouns after the referent followed by a copula or an action ("he is on the left")."""
        v = self.v
        found = []
        for k in range(after + 1, self.n):
            nxt = self.at(k + 1)
            if "predicate-nouns" in self.r and nxt in v.modals and self.at(k + 2) in v.copulas:
                nxt = self.at(k + 2)  # "he would be ..."
            if self.t[k] in v.pronoun_subjects and (nxt in v.copulas or nxt in v.actions):
                found.append(k)
        return found


def tag_tokens(tokens: list[str], v: Vocabulary) -> tuple[str, ...]:
    """The tags of one tokenised expression, in :data:`TAGS` order (``category-only`` if none)."""
    parse = Parse(tokens, v)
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
        first = parse.first_pronoun()
        head = parse.fallback_head() if first is None and "fallback-head" in parse.r else None
        if first is not None:  # "i need to pick up james. he is on the left."
            parse.chain(first + 1)
        elif head is not None:
            parse.premodifiers(head)
            parse.chain(head + 1)
    tags = [tag for tag in TAGS if tag in parse.tags]
    return tuple(tags) if tags else ("category-only",)
