"""Escaping of entry text for every output format: HTML, LaTeX, Markdown.

Every string that comes from a board entry (method names, authors, descriptions, URLs, model
names, rules, sources) goes through one of these before it reaches a rendered file.

    html_text("<script>alert(1)</script>")   # '&lt;script&gt;alert(1)&lt;/script&gt;'
    latex_text("50% of a_b & c")             # '50\\% of a\\_b \\& c'
    markdown_text("a | b")                   # 'a \\| b'
    safe_url("javascript:alert(1)")          # None: only http(s) URLs become links
"""

from __future__ import annotations

import html
import re
from urllib.parse import urlsplit

_LATEX_MAP = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "<": r"\textless{}",
    ">": r"\textgreater{}",
    "|": r"\textbar{}",
}
_LATEX_RE = re.compile("|".join(re.escape(c) for c in _LATEX_MAP))
# Characters pdflatex cannot typeset from a plain utf8 input without extra packages.
_LATEX_UNICODE = {
    "≥": r"$\geq$",
    "≤": r"$\leq$",
    "±": r"$\pm$",
    "×": r"$\times$",
    "→": r"$\rightarrow$",
    "–": "--",
    "—": "---",
    "‘": "`",
    "’": "'",
    "“": "``",
    "”": "''",
    "…": r"\ldots{}",
    "\u00a0": "~",
}
_CONTROL_RE = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")
_WHITESPACE_RE = re.compile(r"\s+")
_MARKDOWN_SPECIAL = re.compile(r"([\\`*_\[\]|~$])")
_MARKDOWN_AUTOLINK = re.compile(r"(?i):(?=//)|(?<=\bwww)\.")  # what GitHub's autolink extension turns into links


def one_line(text: object) -> str:
    """``text`` as a string on one line: control characters dropped, runs of whitespace collapsed."""
    return _WHITESPACE_RE.sub(" ", _CONTROL_RE.sub("", str(text))).strip()


def html_text(text: object) -> str:
    """Escape ``text`` for HTML element content and quoted attribute values (``& < > " '``)."""
    return html.escape(_CONTROL_RE.sub("", str(text)), quote=True)


def latex_text(text: object) -> str:
    """Escape ``text`` for LaTeX: ``\\ & % $ # _ { } ~ ^`` and ``< > | "``; common symbols become math."""
    line = one_line(text)
    escaped = _LATEX_RE.sub(lambda match: _LATEX_MAP[match.group(0)], line)
    out = []
    for char in escaped:
        if char in _LATEX_UNICODE:
            out.append(_LATEX_UNICODE[char])
        elif ord(char) < 128 or char.isalpha():
            out.append(char)  # accented letters are fine with \usepackage[utf8]{inputenc} (the default since 2018)
        else:
            out.append("?")
    return "".join(out)


def markdown_text(text: object) -> str:
    """Escape ``text`` for a GitHub-flavoured Markdown table cell: one line, no markup, no HTML, no pipes.

    ``\\ ` * _ [ ] | ~ $`` get a backslash (``$`` starts math on GitHub), ``& < >`` become entities;
    the ``:`` of ``://`` and the ``.`` of ``www.`` get a backslash too, so that no URL in a name becomes a link
    (e-mail addresses still do: GitHub links them whatever the escaping). Checked with cmarkgfm,
    GitHub's own renderer (tests/test_leaderboard_markdown.py).
    """
    line = one_line(text)
    line = line.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    line = _MARKDOWN_SPECIAL.sub(r"\\\1", line)
    return _MARKDOWN_AUTOLINK.sub(lambda match: "\\" + match.group(0), line)


def safe_url(url: object) -> str | None:
    """``url`` when it is an absolute http(s) URL without whitespace or quotes, else ``None``.

    Only such URLs become links; anything else (``javascript:``, ``data:``, relative paths) is
    shown as text, so an entry cannot smuggle script into a page through a link.
    """
    if not isinstance(url, str):
        return None
    text = url.strip()
    if not text or any(ch.isspace() or ch in "\"'<>`\\" for ch in text):
        return None
    try:
        parts = urlsplit(text)
    except ValueError:
        return None
    if parts.scheme.lower() not in ("http", "https") or not parts.netloc:
        return None
    return text
