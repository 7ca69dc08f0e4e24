"""The README and docs/: a README that fits on a screen, pages that link, tables that are code.

The README says what the project is, shows one figure, the quick start and the commands
people use most, and links to docs/ for the rest; these tests keep it that way: its length,
a link to every page, every relative link and anchor resolving, every file path and module
named in the text existing, every `quad-ftc` command line in a code block parsing with the
options the command has, and the generated tables (metric definitions, topics) equal to
the code's.
"""

from importlib.metadata import entry_points
from pathlib import Path
import re
import shlex
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / 'README.md'
DOCS = ROOT / 'docs'
PAGES = sorted(DOCS.glob('*.md'))
TEXTS = [README, *PAGES]
# "A README that fits on a screen" (issue 21): what the project is, the quick start, the
# commands people use most and links; everything else is a page of docs/.
MAX_README_LINES = 400
# The quick start's commands.
QUICK_START = ('make demo', 'make test', 'make test-fast')

LINK = re.compile(r'!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(([^()\s]+)\)')
HEADING = re.compile(r'^(#{1,6})\s+(.*?)\s*#*\s*$')
# Paths in backticks: from the repository's root, or inside the package (core/sim/runner.py).
ROOT_PATH = re.compile(r'`((?:quad_ftc|config|test|bench|launch|docs)/[\w./-]*)`')
PACKAGE_PATH = re.compile(r'`((?:core|analysis|bag|campaign|graph|ros|nodes)/[\w./-]*)`')
MODULE = re.compile(r'`(quad_ftc(?:\.\w+)+)`')
MAKE = re.compile(r'`make ([a-z][\w-]*)')   # in prose; a code line starting `make X` too


def _prose(path):
    """Give the lines of a page that are not code (indented blocks, after a blank line)."""
    lines, in_code, previous_blank = [], False, True
    for line in path.read_text().splitlines():
        if line.startswith('    ') and (in_code or previous_blank) and line.strip():
            in_code = True
        elif line.strip():
            in_code = False
            lines.append(line)
        previous_blank = not line.strip()
    return lines


def _code(path):
    """Give the lines of a page's indented code blocks, unindented."""
    lines, in_code, previous_blank = [], False, True
    for line in path.read_text().splitlines():
        if line.startswith('    ') and (in_code or previous_blank) and line.strip():
            in_code = True
            lines.append(line[4:])
        elif line.strip():
            in_code = False
        previous_blank = not line.strip()
    return lines


def _anchors(path):
    """Yield the anchors GitHub gives a page's headings (lower case, punctuation dropped)."""
    seen = {}
    for line in _prose(path):
        match = HEADING.match(line)
        if not match:
            continue
        slug = re.sub(r'[^\w\- ]', '', match.group(2).lower()).replace(' ', '-')
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        yield slug if count == 0 else f'{slug}-{count}'


def _links(path):
    for line in _prose(path):
        for target in LINK.findall(line):
            if not re.match(r'[a-z]+:', target):   # http:, https:, mailto: are not checked
                yield target


def test_the_readme_fits_on_a_screen():
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_README_LINES, len(lines)


def test_the_readme_opens_with_one_figure_and_the_quick_start():
    text = README.read_text()
    top = text[:text.index('\n## ')]
    figures = re.findall(r'!\[[^\]]*\]\(([^)]+)\)', text)
    assert len(figures) == 1 and figures[0] in top, figures
    assert figures[0].startswith('docs/figures/') and (ROOT / figures[0]).is_file()
    quick_start = text[text.index('## Quick start'):]
    quick_start = quick_start[:quick_start.index('\n## ')]
    for command in QUICK_START:
        assert re.search(rf'{command}(?![\w-])', quick_start), command


def test_every_docs_page_is_linked_from_the_readme():
    linked = {(README.parent / target.split('#')[0]).resolve() for target in _links(README)}
    assert PAGES and [page for page in PAGES if page.resolve() not in linked] == []


@pytest.mark.parametrize('path', TEXTS, ids=lambda path: path.name)
def test_every_relative_link_resolves(path):
    bad = []
    for target in _links(path):
        file, _, anchor = target.partition('#')
        resolved = (path.parent / file).resolve() if file else path
        if not resolved.exists():
            bad.append(f'{target}: no such file')
        elif anchor and resolved.suffix == '.md' and anchor not in set(_anchors(resolved)):
            bad.append(f'{target}: no such heading in {resolved.name}')
    assert bad == []


@pytest.mark.parametrize('path', TEXTS, ids=lambda path: path.name)
def test_every_path_and_module_named_exists(path):
    text = path.read_text()
    bad = []
    # Left out: placeholders (config/NAME.yaml) and ranges (config/cases/case1..6.yaml).
    real = [(ROOT, name) for name in ROOT_PATH.findall(text)] + [
        (ROOT / 'quad_ftc', name) for name in PACKAGE_PATH.findall(text)]
    for base, name in real:
        if not re.search(r'\.\.|\b[A-Z][A-Z_]+\b', name) and not (base / name).exists():
            bad.append(name)
    for dotted in MODULE.findall(text):
        parts = dotted.split('.')
        # The longest prefix that is a module or package; what follows it is a name in it.
        for n in range(len(parts), 0, -1):
            base = ROOT.joinpath(*parts[:n])
            module = base.with_suffix('.py') if base.with_suffix('.py').is_file() else (
                base / '__init__.py')
            if module.is_file():
                break
        else:
            bad.append(dotted)
            continue
        if parts[n:] and not re.search(rf'\b{parts[n]}\b', module.read_text()):
            bad.append(dotted)
    assert bad == []


def test_every_make_target_named_is_the_makefiles():
    makefile = (ROOT / 'Makefile').read_text()
    targets = set(re.findall(r'^([a-z][\w-]*):', makefile, re.MULTILINE))
    named = {target for path in TEXTS for target in MAKE.findall(path.read_text())}
    named |= {line.split()[1] for path in TEXTS for line in _code(path)
              if line.startswith('make ')}
    assert {command.split()[1] for command in QUICK_START} <= named
    assert named <= targets, sorted(named - targets)


def _help(monkeypatch, capsys, words):
    """Return what ``quad-ftc WORDS --help`` prints, from the installed command itself."""
    (script,) = entry_points(group='console_scripts', name='quad-ftc')
    main = script.load()
    monkeypatch.setattr(sys, 'argv', ['quad-ftc', *words, '--help'])
    try:
        status = main()
    except SystemExit as exit_:   # a main that lets argparse's exit through
        status = exit_.code
    assert status in (0, None), words
    return capsys.readouterr().out


def test_every_command_line_in_the_docs_is_a_command_with_those_options(monkeypatch, capsys):
    lines = {}
    for path in TEXTS:
        for line in _code(path):
            if line.startswith('quad-ftc '):
                words = shlex.split(line.split('  #')[0])[1:]
                command = words[:2] if words[0] in ('campaign', 'bag') else words[:1]
                options = {word.strip('[]').split('=')[0] for word in words
                           if word.strip('[').startswith('--')}
                lines.setdefault(tuple(command), set()).update(options)
    assert {('sim',), ('fly',), ('score',), ('report',), ('campaign', 'run')} <= set(lines)
    bad = []
    for command, options in sorted(lines.items()):
        text = _help(monkeypatch, capsys, list(command))
        bad += [(command, option) for option in sorted(options)
                if not re.search(rf'(?<![\w-]){re.escape(option)}(?![\w-])', text)]
    assert bad == []


def _section(path, name):
    text = path.read_text()
    begin, end = f'<!-- {name}:begin -->\n', f'\n<!-- {name}:end -->'
    # One copy of each generated table in all the docs, so none can go stale.
    assert sum(page.read_text().count(begin) for page in TEXTS) == 1, name
    return text[text.index(begin) + len(begin):text.index(end)]


def test_the_metric_definitions_are_the_code_definitions():
    from quad_ftc.core.score.metrics import DEFINITIONS, metric_definitions_markdown
    assert _section(DOCS / 'scorecard.md', 'metrics') == metric_definitions_markdown()
    assert len(DEFINITIONS) >= 10


def test_the_topic_table_is_the_code_table():
    from quad_ftc.graph.topics import markdown_table
    assert _section(DOCS / 'graph.md', 'topics') == markdown_table()
