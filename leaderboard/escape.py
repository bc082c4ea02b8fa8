"""Escaping of entry text for every output format: HTML, LaTeX, Markdown.

Every string that comes from a board entry (method names, authors, descriptions, URLs, model
names, rules, sources) goes through one of these before it reaches a rendered file.

    html_text("<script>alert(1)</script>")   # '&lt;script&gt;alert(1)&lt;/script&gt;'
    latex_text("50% of a_b & c")             # '50\\% of a\\_b \\& c'
    latex_text("α-net")                      # '\\ensuremath{\\alpha}-net' (pylatexenc); CJK raises LatexError
    markdown_text("a | b")                   # 'a \\| b'
    safe_url("javascript:alert(1)")          # None: only http(s) URLs become links
"""

from __future__ import annotations

import functools
import html
import re
from typing import Any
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


class LatexError(ValueError):
    """A character pdflatex cannot typeset from the tables' preamble (CJK, Cyrillic, emoji, ...)."""

    def __init__(self, char: str) -> None:
        super().__init__(
            f"character {char!r} (U+{ord(char):04X}) has no form pdflatex can typeset with the tables' preamble "
            "(T1 fonts, no CJK or Cyrillic packages): write the name in Latin letters"
        )
        self.char = char


def latex_text(text: object) -> str:
    """Escape ``text`` for pdflatex: ``\\ & % $ # _ { } ~ ^`` and ``< > |``; other characters through
    pylatexenc's unicode-to-LaTeX (``é`` -> ``\\'e``, ``α`` -> ``\\ensuremath{\\alpha}``). A character
    without a form that compiles with the documented preamble (:data:`LATEX_MACROS`) raises :class:`LatexError`."""
    line = one_line(text)
    escaped = _LATEX_RE.sub(lambda match: _LATEX_MAP[match.group(0)], line)
    out = []
    for char in escaped:
        if char in _LATEX_UNICODE:
            out.append(_LATEX_UNICODE[char])
        elif ord(char) < 128:
            out.append(char)
        else:
            out.append(_unicode_to_latex(char))
    return "".join(out)


# The macros pylatexenc may write that compile with pdflatex, T1 fontenc and the LaTeX kernel alone
# (text accents, the T1 letters, the kernel's text symbols) and the math symbols of plain LaTeX.
# tests/leaderboard/test_leaderboard_latex.py compiles every one of them.
LATEX_TEXT_MACROS = frozenset(
    "' ` ^ \" ~ = . u v H c k r d b "
    "ss SS o O ae AE oe OE aa AA l L i j dh DH th TH ng NG dj DJ "
    "textquotedblleft textquotedblright textquoteleft textquoteright textendash textemdash texteuro "
    "textdegree texttrademark textregistered textcopyright textsection textparagraph textdagger textdaggerdbl "
    "textsterling pounds textyen textcent textbullet textperiodcentered textellipsis ldots "
    "guillemotleft guillemotright guilsinglleft guilsinglright quotedblbase quotesinglbase "
    "textexclamdown textquestiondown textonehalf textonequarter textthreequarters textmu textordfeminine "
    "textordmasculine textonesuperior texttwosuperior textthreesuperior textbrokenbar textcurrency "
    "textasciimacron textasciiacute textasciidieresis textasciicaron textasciibreve textacutedbl "
    "textquotesingle textquotedbl textbackslash textasciitilde textasciicircum textbar textless textgreater "
    "textnumero textmusicalnote textlangle textrangle textminus textdiv textlnot "
    "textperthousand textestimated textcelsius textohm textmho textleaf textborn textdied".split()
)
LATEX_MATH_MACROS = frozenset(
    "alpha beta gamma delta epsilon varepsilon zeta eta theta vartheta iota kappa lambda mu nu xi pi varpi "
    "rho varrho sigma varsigma tau upsilon phi varphi chi psi omega Gamma Delta Theta Lambda Xi Pi Sigma "
    "Upsilon Phi Psi Omega pm mp times div cdot ast star circ bullet leq geq neq approx equiv sim simeq cong "
    "propto infty partial nabla forall exists emptyset in ni notin subset supset subseteq supseteq cap cup "
    "wedge vee neg setminus leftarrow rightarrow uparrow downarrow leftrightarrow Leftarrow Rightarrow "
    "Leftrightarrow mapsto cdots ldots vdots ddots prime ell hbar Re Im aleph wp sum prod int oint surd "
    "perp parallel mid angle triangle nearrow searrow swarrow nwarrow ll gg prec succ".split()
)
_MACRO_RE = re.compile(r"\\ensuremath\{\\([A-Za-z]+)\}|\\([A-Za-z]+|.)")


@functools.cache
def _encoder() -> Any:
    """pylatexenc's encoder (imported on first use): unknown characters raise, quietly (this module says why)."""
    from pylatexenc.latexencode import UnicodeToLatexEncoder  # type: ignore[import-untyped]

    return UnicodeToLatexEncoder(unknown_char_policy="fail", unknown_char_warning=False, non_ascii_only=True)


def _unicode_to_latex(char: str) -> str:
    """One non-ASCII character through pylatexenc, or :class:`LatexError` where its form would not compile."""
    try:
        converted = _encoder().unicode_to_latex(char)
    except ValueError:
        raise LatexError(char) from None
    for match in _MACRO_RE.finditer(converted):
        math, text = match.group(1), match.group(2)
        if (math is not None and math not in LATEX_MATH_MACROS) or (text is not None and text not in LATEX_TEXT_MACROS):
            raise LatexError(char)
    return converted


def latex_problem(text: object) -> str | None:
    """Why ``text`` cannot go into the LaTeX tables (:class:`LatexError`'s message), or None when it can."""
    try:
        latex_text(text)
    except LatexError as error:
        return str(error)
    return None


def markdown_text(text: object) -> str:
    """Escape ``text`` for a GitHub-flavoured Markdown table cell: one line, no markup, no HTML, no pipes.

    ``\\ ` * _ [ ] | ~ $`` get a backslash (``$`` starts math on GitHub), ``& < >`` become entities;
    the ``:`` of ``://`` and the ``.`` of ``www.`` get a backslash too, so that no URL in a name becomes a link
    (e-mail addresses still do: GitHub links them whatever the escaping). Checked with cmarkgfm,
    GitHub's own renderer (tests/leaderboard/test_leaderboard_markdown.py).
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
