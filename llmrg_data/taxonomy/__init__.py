"""Expression types: a deterministic, versioned, multi-label taxonomy of referring expressions.

    from llmrg_data.taxonomy import expression_tags, tags_for
    expression_tags("follow the car in front of us in the left lane")   # ["spatial"]
    expression_tags("park behind the van")                              # ["category-only"]
    expression_tags("the ball closest to the robot", vocabulary="tabletop-v1")   # ["spatial", "ordinal"]
    tags_for(list_of_texts, "driving-v1")                               # one list per text (taxonomy 1.0)
    TAXONOMY_VERSION                                                    # the default vocabulary, "driving-v2"

The tags (``color``, ``spatial``, ``relational``, ``ordinal``, ``action``, ``category-only``) say
how the expression identifies its *referent*, a property of the data, not of a prediction. Every
call names its vocabulary (default: the driving one); there is no process-wide choice. The parts,
each importing only those listed before it:

- :mod:`~llmrg_data.taxonomy.vocabulary`: the versioned JSON word lists beside it, loaded, and the
  default vocabulary of a dataset or a prepared file (:func:`vocabulary_for_dataset`);
- :mod:`~llmrg_data.taxonomy.tokens`: words, contractions and joined phrases;
- :mod:`~llmrg_data.taxonomy.phrases` and :mod:`~llmrg_data.taxonomy.rules`: the reading of one
  tokenised expression (its referent, its modifiers);
- :mod:`~llmrg_data.taxonomy.tagger`: the public functions above.

docs/scoring.md explains the rules and the labelling guide the tagger is measured against.
"""

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from llmrg_data.taxonomy.tagger import explain, expression_tags, tag_column, tags_for, word_lists
    from llmrg_data.taxonomy.tokens import tokenize
    from llmrg_data.taxonomy.vocabulary import (
        DEFAULT_VOCABULARIES,
        TAGS,
        TAXONOMY_VERSION,
        Vocabulary,
        load_vocabulary,
        vocabulary_for_data,
        vocabulary_for_dataset,
    )

_WHERE = {
    **dict.fromkeys(("explain", "expression_tags", "tag_column", "tags_for", "word_lists"), "tagger"),
    "tokenize": "tokens",
    **dict.fromkeys(
        (
            "DEFAULT_VOCABULARIES",
            "TAGS",
            "TAXONOMY_VERSION",
            "Vocabulary",
            "load_vocabulary",
            "vocabulary_for_data",
            "vocabulary_for_dataset",
        ),
        "vocabulary",
    ),
}
__all__ = [
    "DEFAULT_VOCABULARIES",
    "TAGS",
    "TAXONOMY_VERSION",
    "Vocabulary",
    "explain",
    "expression_tags",
    "load_vocabulary",
    "tag_column",
    "tags_for",
    "tokenize",
    "vocabulary_for_data",
    "vocabulary_for_dataset",
    "word_lists",
]


def __getattr__(name: str) -> Any:
    """Import the public names lazily: scoring data whose types prepare stored never loads the rules."""
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(f"llmrg_data.taxonomy.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'llmrg_data.taxonomy' has no attribute {name!r}")
