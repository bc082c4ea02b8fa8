"""The LaTeX tables compile with pdflatex and fit their column (skips with a reason where TeX is missing).

Debian: ``apt-get install -y texlive-latex-base texlive-latex-recommended texlive-publishers
texlive-fonts-recommended lmodern poppler-utils`` (booktabs and tabularx; IEEEtran.cls; the Times
metrics IEEEtran loads; pdffonts). With ``LLMRG_REQUIRE_LATEX=1`` (``.ci/run`` as root) a missing
tool fails the test instead of skipping it.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from test_leaderboard_render import LATEX_NAME, write_fake_board

from leaderboard import build
from leaderboard.render_latex import PREAMBLE

REQUIRE_LATEX = os.environ.get("LLMRG_REQUIRE_LATEX") == "1"


def _missing(reason: str) -> None:
    """Skip with ``reason``; fail where CI installed TeX and requires it (``LLMRG_REQUIRE_LATEX=1``)."""
    if REQUIRE_LATEX:
        pytest.fail(f"LLMRG_REQUIRE_LATEX=1 but {reason}")
    pytest.skip(reason)


def _tex_file(name: str, package: str) -> None:
    kpsewhich = shutil.which("kpsewhich")
    if kpsewhich is not None and not subprocess.run([kpsewhich, name], capture_output=True, text=True).stdout.strip():
        _missing(f"{name} not found (Debian: apt-get install -y {package})")


def _pdflatex() -> str:
    binary = shutil.which("pdflatex")
    if binary is None:
        _missing("pdflatex not found (Debian: apt-get install -y texlive-latex-base texlive-latex-recommended)")
    assert binary is not None
    _tex_file("booktabs.sty", "texlive-latex-recommended")
    _tex_file("tabularx.sty", "texlive-latex-base")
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
        "\\documentclass{article}\n" + PREAMBLE + "\\begin{document}\n\\input{tables.tex}\n\\end{document}\n"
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


def _pdffonts() -> str:
    binary = shutil.which("pdffonts")
    if binary is None:
        _missing("pdffonts not found (Debian: apt-get install -y poppler-utils)")
    assert binary is not None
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


# --- every table, every layout, every --ci style, in IEEEtran and article -------------------------
# IEEEtran's conference class (two columns: \columnwidth 252 pt, \textwidth 516 pt) and a plain article.
IEEE = "\\documentclass[conference]{IEEEtran}\n"
ARTICLE = "\\documentclass{article}\n"
OVERFULL = re.compile(r"Overfull \\hbox \(([\d.]+)pt too wide\)")


def _paper(folder: Path, name: str, documentclass: str) -> Path:
    """A paper that \\input{tables.tex} with the preamble docs/leaderboard.md gives."""
    tex = folder / f"{name}.tex"
    tex.write_text(documentclass + PREAMBLE + "\\begin{document}\n\\input{tables.tex}\n\\end{document}\n")
    return tex


def check_pdf(binary: str, pdffonts: str, tex: Path) -> None:
    """``tex`` compiles without an error, no line is over 1 pt too wide, and no font is a Type 3 font."""
    run = _compile(binary, tex)
    log = tex.with_suffix(".log").read_text(errors="replace")
    assert run.returncode == 0 and "\n! " not in log, f"{tex}: {log[-3000:]}"
    assert "Missing character" not in log, tex
    widths = [float(w) for w in OVERFULL.findall(log)]
    if widths and max(widths) > 1.0:
        at = log.index("Overfull \\hbox")
        raise AssertionError(f"{tex}: Overfull \\hbox up to {max(widths)} pt: {log[at : at + 400]}")
    fonts = _fonts(pdffonts, tex.with_suffix(".pdf"))
    assert fonts and not [f for f in fonts if f[1] == "Type 3"], fonts


def _times_stand_in(folder: Path) -> None:
    """Where the Times metrics IEEEtran loads at its start are not installed (texlive-fonts-recommended),
    font definition files in ``folder`` that map Times to Latin Modern, which the preamble selects anyway."""
    for encoding in ("OT1", "T1"):
        lines = [f"\\ProvidesFile{{{encoding.lower()}ptm.fd}}[test: Times stands in as Latin Modern]"]
        lines.append(f"\\DeclareFontFamily{{{encoding}}}{{ptm}}{{}}")
        for series, target in (("m", "m"), ("b", "bx"), ("bx", "bx")):
            for shape in ("n", "it", "sl", "sc"):
                lines.append(
                    f"\\DeclareFontShape{{{encoding}}}{{ptm}}{{{series}}}{{{shape}}}{{<->ssub * lmr/{target}/{shape}}}{{}}"
                )
        (folder / f"{encoding.lower()}ptm.fd").write_text("\n".join(lines) + "\n")


def _ieee_times() -> bool:
    """Whether IEEEtran's Times metrics are installed (IEEEtran.cls itself is required)."""
    _tex_file("IEEEtran.cls", "texlive-publishers")
    kpsewhich = shutil.which("kpsewhich")
    found = bool(kpsewhich) and bool(
        subprocess.run([kpsewhich, "ptmr7t.tfm"], capture_output=True, text=True).stdout.strip()
    )
    if not found and REQUIRE_LATEX:
        pytest.fail(
            "LLMRG_REQUIRE_LATEX=1 but the Times metrics IEEEtran loads are missing (texlive-fonts-recommended)"
        )
    return found


def compile_every_layout(board: Path, out: Path) -> list[str]:
    """Build ``board`` in both layouts with every --ci style and compile each in IEEEtran conference and in
    article: ``single`` as ``table`` in a column and in a plain article, ``double`` as ``table*`` and standalone."""
    binary, pdffonts = _pdflatex(), _pdffonts()
    _tex_file("lmodern.sty", "lmodern")
    times = _ieee_times()
    checked = []
    for layout in ("single", "double"):
        for ci in (None, "pm", "brackets"):
            site = out / f"{layout}-{ci or 'none'}"
            files = build(board, site, ci=ci, latex_layout=layout).files
            tables = files["tables.tex"].read_text()
            assert ("\\begin{table*}" in tables) == (layout == "double")
            if not times:
                _times_stand_in(site)
            papers = [_paper(site, "ieee", IEEE)]
            papers.append(_paper(site, "article", ARTICLE) if layout == "single" else files["tables-standalone.tex"])
            for paper in papers:
                check_pdf(binary, pdffonts, paper)
                checked.append(f"{layout} {ci} {paper.stem}")
    return checked


def test_every_table_fits_on_the_synthetic_board(tmp_path: Path) -> None:
    board = write_fake_board(tmp_path)
    from test_leaderboard_render import write_rescored

    write_rescored(board, "greek", "α-Net (Éclair–ß, naïve)", {"val": 0.5, "test": 0.52})
    write_rescored(board, "long", "LLM-RG/Qwen2-VL-7B+GroundingDINO_swin-T:v2.1", {"val": 0.4, "test": 0.41})
    checked = compile_every_layout(board, tmp_path / "sites")
    assert len(checked) == 12  # 2 layouts x 3 --ci styles x (IEEEtran, article or standalone)
    text = (tmp_path / "sites" / "single-none" / "tables.tex").read_text()
    assert r"\ensuremath{\alpha}-\allowbreak{}Net" in text and "α" not in text  # pylatexenc's form, not the raw letter


def test_every_table_fits_on_the_demo_board(tmp_path: Path) -> None:
    from llmrg_data.demo.pipeline import run_demo

    run_demo(tmp_path / "demo", n_frames=12)
    compile_every_layout(tmp_path / "demo" / "board", tmp_path / "sites")


@pytest.fixture(scope="module")
def talk2car_board(tmp_path_factory: pytest.TempPathFactory, shared_data: Path) -> Path:
    """The board `leaderboard talk2car` builds: the real C4AV predictions re-scored on val and test, and the
    published rows (prepared from ../shared/data; skips without it)."""
    from leaderboard.talk2car import build_talk2car

    out = tmp_path_factory.mktemp("talk2car-site")
    build_talk2car(out, shared_data=shared_data, n_boot=50)
    return out / "board"


def test_every_table_fits_on_the_talk2car_board(talk2car_board: Path, tmp_path: Path) -> None:
    compile_every_layout(talk2car_board, tmp_path / "sites")


def test_every_allowed_macro_compiles(tmp_path: Path) -> None:
    """Each macro escape.py lets through (pylatexenc's forms) compiles with the documented preamble."""
    from leaderboard.escape import LATEX_MATH_MACROS, LATEX_TEXT_MACROS

    binary, pdffonts = _pdflatex(), _pdffonts()
    _tex_file("lmodern.sty", "lmodern")
    accents = {m for m in LATEX_TEXT_MACROS if len(m) == 1 or m in ("u", "v", "H", "c", "k", "r", "d", "b")}
    body = " ".join(f"\\{m}{{a}}" if m in accents else f"{{\\{m}}}" for m in sorted(LATEX_TEXT_MACROS))
    body += " " + " ".join(f"\\ensuremath{{\\{m}}}" for m in sorted(LATEX_MATH_MACROS))
    tex = tmp_path / "macros.tex"
    tex.write_text(ARTICLE + PREAMBLE + "\\begin{document}\n\\sloppy " + body + "\n\\end{document}\n")
    check_pdf(binary, pdffonts, tex)
