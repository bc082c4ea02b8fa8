"""The LaTeX tables compile with pdflatex (skips with a reason where pdflatex or booktabs is missing).

Debian: ``apt-get install -y texlive-latex-base texlive-latex-recommended`` (booktabs is in the latter).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from test_leaderboard_render import LATEX_NAME, write_fake_board

from leaderboard import build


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
    paper.write_text(
        "\\documentclass{article}\n\\usepackage{booktabs}\n\\begin{document}\n\\input{tables.tex}\n\\end{document}\n"
    )
    run = _compile(binary, paper)
    assert run.returncode == 0, paper.with_suffix(".log").read_text(errors="replace")[-3000:]
    assert result.files["tables.tex"].exists()


def test_broken_latex_is_caught(tmp_path: Path) -> None:
    """The check above can fail: an unescaped underscore outside math stops pdflatex."""
    binary = _pdflatex()
    bad = tmp_path / "bad.tex"
    bad.write_text("\\documentclass{article}\n\\begin{document}\na_b & c\n\\end{document}\n")
    assert _compile(binary, bad).returncode != 0
