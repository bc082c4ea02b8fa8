"""The taxonomy's public functions: the tags of an expression, of many, and why.

expression_tags("park behind the van")                        # ["category-only"] (driving-v2)
expression_tags("the ball closest to the robot", "tabletop-v1")   # ["spatial", "ordinal"]
tags_for(list_of_texts, "driving-v1")                         # one list per text, each text parsed once
explain("the red car on the left")                            # tokens, mentions, referent, tags
tag_column(table.column("expression"), "driving-v2")          # list<string> per row (what prepare stores)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import lru_cache

import pyarrow as pa

from llmrg_data.taxonomy.rules import Parse, tag_tokens
from llmrg_data.taxonomy.tokens import tokenize
from llmrg_data.taxonomy.vocabulary import TAXONOMY_VERSION, Vocabulary, load_vocabulary, resolve_vocabulary


@lru_cache(maxsize=65536)
def _tags_cached(text: str, name: str) -> tuple[str, ...]:
    v = load_vocabulary(name)
    return tag_tokens(tokenize(text, v), v)


def expression_tags(text: str | None, vocabulary: str | Vocabulary | None = None) -> list[str]:
    """The expression-type tags of one referring expression (:mod:`llmrg_data.taxonomy`);
    ``vocabulary``: a name or a :class:`Vocabulary` (default: the driving one, ``driving-v2``)."""
    if not text:
        return ["category-only"]
    name = vocabulary.name if isinstance(vocabulary, Vocabulary) else (vocabulary or TAXONOMY_VERSION)
    return list(_tags_cached(text, name))


def tags_for(texts: Iterable[str | None], vocabulary: str | Vocabulary | None = None) -> list[list[str]]:
    """Tags for many expressions; each distinct text is parsed once."""
    name = resolve_vocabulary(vocabulary).name
    cache: dict[str | None, list[str]] = {}
    out = []
    for text in texts:
        tags = cache.get(text)
        if tags is None:
            tags = cache[text] = expression_tags(text, name)
        out.append(tags)
    return out


def tag_column(expressions: pa.Array | pa.ChunkedArray, vocabulary: str | Vocabulary | None = None) -> pa.Array:
    """The tags of every expression as a ``list<string>`` array, each distinct text tagged once
    (a null expression gets a null)."""
    import pyarrow.compute as pc

    from llmrg_data.arrow import one_array

    encoded = pc.dictionary_encode(one_array(expressions))
    name = resolve_vocabulary(vocabulary).name
    tags = pa.array([expression_tags(text, name) for text in encoded.dictionary.to_pylist()], pa.list_(pa.string()))
    return pc.take(tags, encoded.indices)


def explain(text: str, vocabulary: str | Vocabulary | None = None) -> dict[str, object]:
    """The tokens, the mentions, the referent and the tags of ``text`` (for debugging rules)."""
    v = resolve_vocabulary(vocabulary)
    parse = Parse(tokenize(text, v), v)
    mentions = parse.mentions()
    return {
        "tokens": parse.t,
        "mentions": [parse.t[m] for m in mentions],
        "referent": parse.t[mentions[0]] if mentions else None,
        "tags": expression_tags(text, v),
        "version": v.name,
    }


def word_lists(vocabulary: str | Vocabulary | None = None) -> dict[str, Sequence[str]]:
    """Every word list of a vocabulary, sorted (the documentation is generated from this)."""
    return dict(resolve_vocabulary(vocabulary).word_lists())
