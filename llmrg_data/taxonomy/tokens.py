"""The taxonomy's tokens: lower-cased words, contractions expanded, the vocabulary's phrases joined.

tokenize("Park behind the pickup truck")                 # [..., "pickup_truck"] (driving-v2)
tokenize("the ball's left side", "tabletop-v1")          # a vocabulary by name, or a Vocabulary
"""

from __future__ import annotations

import re
from collections.abc import Mapping

from llmrg_data.taxonomy.vocabulary import Vocabulary, resolve_vocabulary

_TOKEN = re.compile(r"[a-z0-9]+(?:['’-][a-z0-9]+)*|[.!?;:,]")


def _token_parts(token: str, v: Vocabulary) -> tuple[str, ...]:
    """One regex token's words: contractions expanded, a possessive 's dropped, other
    apostrophes removed, a hyphenated word split unless it is a known word or phrase."""
    if token in v.contractions:
        return tuple(v.contractions[token].split())
    if token.endswith("'s"):
        token = token[:-2]
    elif "'" in token:
        token = token.replace("'", "")
    if "-" in token and token not in v.hyphen_words and token not in v.phrases:
        return tuple(part for part in token.split("-") if part)
    return (token,)


def tokenize(text: str, vocabulary: str | Vocabulary | None = None) -> list[str]:
    """Lower-cased word tokens with contractions expanded and the vocabulary's phrases joined."""
    v = resolve_vocabulary(vocabulary)
    raw: list[str] = []
    cache = v.token_parts
    for token in _TOKEN.findall(text.lower().replace("’", "'")):
        parts = cache.get(token)
        if parts is None:
            parts = _token_parts(token, v)
            if len(cache) < 100_000:
                cache[token] = parts
        raw += parts
    out: list[str] = []
    i, n = 0, len(raw)
    while i < n:
        word = raw[i]
        longest = v.phrase_starts.get(word)  # (most words start no phrase: no join is tried for them)
        found = _phrase_at(raw, i, longest, v.phrases) if longest else None
        if found is None:
            out.append(v.phrases.get(word, word))
            i += 1
        else:
            out.append(found[0])
            i += found[1]
    return out


def _phrase_at(raw: list[str], i: int, longest: int, phrases: Mapping[str, str]) -> tuple[str, int] | None:
    """The joined form and length of the longest phrase (at most ``longest`` words) at ``raw[i]``."""
    for size in range(min(longest, len(raw) - i), 1, -1):
        phrase = " ".join(raw[i : i + size])
        if phrase in phrases:
            return phrases[phrase], size
    return None
