"""The LaTeX tables compile with pdflatex (skips with a reason where pdflatex or booktabs is missing).

Debian: ``apt-get install -y texlive-latex-base texlive-latex-recommended`` (booktabs is in the latter).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from test_leaderboard_render import LATEX_NAME, write_fake_board

from leaderboard import build
from leaderboard.render_latex import PREAMBLE


def _pdflatex() -> str:
    binary = shutil.which("pdflatex")
    if binary is None:
        pytest.skip("pdflatex not found (Debian: apt-get install -y texlive-latex-base texlive-latex-recommended)")
    kpsewhich = shutil.which("kpsewhich")
    if kpsewhich is not None:
        found = subprocess.run([kpsewhich, "booktabs.sty"], capture_output=True, text=True).stdout.strip()
        if not found:
            pytest.skip("booktabs.sty not found (Debian: apt-get install -y texlive-latex-recommended)")
    return binary


def _compile(binary: str, tex: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [binary, "-interaction=nonstopmode", "-halt-on-error", "-no-shell-escape", tex.name],
        cwd=tex.parent,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_tables_compile_with_pdflatex(tmp_path: Path) -> None:
    binary = _pdflatex()
    result = build(write_fake_board(tmp_path), tmp_path / "site")
    standalone = result.files["tables-standalone.tex"]
    assert LATEX_NAME not in standalone.read_text()  # only the escaped form is in the source
    run = _compile(binary, standalone)
    log = standalone.with_suffix(".log").read_text(errors="replace")
    assert run.returncode == 0, log[-3000:]
    assert standalone.with_suffix(".pdf").stat().st_size > 1000
    assert "! " not in log  # no TeX error at all, even a recovered one
    assert "Undefined control sequence" not in log and "Missing $ inserted" not in log


def test_fragments_compile_when_input_into_a_paper(tmp_path: Path) -> None:
    binary = _pdflatex()
    result = build(write_fake_board(tmp_path), tmp_path / "site")
    paper = tmp_path / "site" / "paper.tex"
    paper.write_text("\\documentclass{article}\n" + PREAMBLE + "\\begin{document}\n\\input{tables.tex}\n\\end{document}\n")
    run = _compile(binary, paper)
    assert run.returncode == 0, paper.with_suffix(".log").read_text(errors="replace")[-3000:]
    assert result.files["tables.tex"].exists()


def test_broken_latex_is_caught(tmp_path: Path) -> None:
    """The check above can fail: an unescaped underscore outside math stops pdflatex."""
    binary = _pdflatex()
    bad = tmp_path / "bad.tex"
    bad.write_text("\\documentclass{article}\n\\begin{document}\na_b & c\n\\end{document}\n")
    assert _compile(binary, bad).returncode != 0


def _pdffonts() -> str:
    binary = shutil.which("pdffonts")
    if binary is None:
        pytest.skip("pdffonts not found (Debian: apt-get install -y poppler-utils)")
    return binary


def _fonts(pdffonts: str, pdf: Path) -> list[tuple[str, str, str]]:
    """(name, type, embedded) of every font in ``pdf``, from pdffonts' fixed-width table."""
    lines = subprocess.run([pdffonts, str(pdf)], capture_output=True, text=True, check=True).stdout.splitlines()
    header = lines[0]
    type_at, emb_at = header.index("type"), header.index("emb")
    out = []
    for line in lines[2:]:
        out.append((line[:type_at].strip(), line[type_at : header.index("encoding")].strip(), line[emb_at:].split()[0]))
    return out


def _outline_fonts_only(fonts: list[tuple[str, str, str]]) -> bool:
    return bool(fonts) and all(kind in ("Type 1", "Type 1C", "TrueType", "CID TrueType") and emb == "yes"
                               for _, kind, emb in fonts)  # fmt: skip


def test_standalone_pdf_has_only_embedded_outline_fonts(tmp_path: Path) -> None:
    """Paper checkers reject Type 3 (bitmap) fonts: T1 encoding needs lmodern, and the document loads it."""
    binary, pdffonts = _pdflatex(), _pdffonts()
    kpsewhich = shutil.which("kpsewhich")
    if kpsewhich and not subprocess.run([kpsewhich, "lmodern.sty"], capture_output=True, text=True).stdout.strip():
        pytest.skip("lmodern.sty not found (Debian: apt-get install -y lmodern)")
    standalone = build(write_fake_board(tmp_path), tmp_path / "site", ci="pm").files["tables-standalone.tex"]
    assert "\\usepackage{lmodern}" in standalone.read_text()
    assert _compile(binary, standalone).returncode == 0, standalone.with_suffix(".log").read_text()[-3000:]
    fonts = _fonts(pdffonts, standalone.with_suffix(".pdf"))
    assert _outline_fonts_only(fonts), fonts
    # The check can fail: the same tables without lmodern get Type 3 bitmap fonts.
    bare = tmp_path / "site" / "bare.tex"
    bare.write_text(standalone.read_text().replace("\\usepackage{lmodern}\n", ""))
    if _compile(binary, bare).returncode == 0:  # (needs the EC bitmap fonts, which texlive-base may lack)
        assert not _outline_fonts_only(_fonts(pdffonts, bare.with_suffix(".pdf")))


def test_ci_styles_in_latex_and_markdown(tmp_path: Path, cli) -> None:
    board = write_fake_board(tmp_path)
    plain = build(board, tmp_path / "plain")
    assert "\\pm" not in plain.files["tables.tex"].read_text()
    assert "Small numbers" not in plain.files["tables.tex"].read_text()
    pm = build(board, tmp_path / "pm", ci="pm")
    latex = pm.files["tables.tex"].read_text()
    assert re.search(r"\\textbf\{62\.00\}\\\\\{\\scriptsize \$\\pm\$\d+\.\d\d\}", latex), latex
    assert "half the width of its 95 \\% confidence interval (frame-adjusted Wilson)" in latex
    assert re.search(r"\*\*62\.00\*\* ±\d+\.\d\d", pm.files["leaderboard.md"].read_text())
    brackets = build(board, tmp_path / "brackets", ci="brackets")
    assert re.search(
        r"\\textbf\{62\.00\}\\\\\{\\scriptsize \[\d+\.\d\d, \d+\.\d\d\]\}", brackets.files["tables.tex"].read_text()
    )
    assert re.search(r"\*\*62\.00\*\* \[\d+\.\d\d, \d+\.\d\d\]", brackets.files["leaderboard.md"].read_text())
    # Reported cells never get an interval.
    assert "70.25}" not in latex and re.search(r"Published \\& Co\$\^\\dagger\$ & 70\.25 &", latex), latex
    from llmrg_data.errors import InputError

    with pytest.raises(InputError, match="ci='x' must be one of pm, brackets"):
        build(board, tmp_path / "bad", ci="x")
    # And with --ci on the command line; its error names the flag.
    ok = cli("leaderboard", "build", "--board", board, "--out", tmp_path / "c", "--ci", "pm")
    assert ok.code == 0, ok
    assert "$\\pm$" in (tmp_path / "c" / "tables.tex").read_text()
    bad = cli("leaderboard", "build", "--board", board, "--out", tmp_path / "d", "--ci", "x")
    assert bad.code == 2 and "--ci 'x' must be one of pm, brackets" in bad.stderr
