"""The README's generated tables are the code's: metric definitions, topics."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _section(name):
    readme = (ROOT / 'README.md').read_text()
    begin, end = f'<!-- {name}:begin -->\n', f'\n<!-- {name}:end -->'
    return readme[readme.index(begin) + len(begin):readme.index(end)]


def test_readme_metric_definitions_are_the_code_definitions():
    from quad_ftc.core.score.metrics import DEFINITIONS, metric_definitions_markdown
    assert _section('metrics') == metric_definitions_markdown()
    assert len(DEFINITIONS) >= 10


def test_readme_topic_table_is_the_code_table():
    from quad_ftc.graph.topics import markdown_table
    assert _section('topics') == markdown_table()
