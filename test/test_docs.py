"""The README and docs/ as a newcomer reads them: the two commands first, a page long, the
exit-status table the code has, no history, every result table made from recorded JSON,
every link resolving."""

import importlib.util
import re
from pathlib import Path

import pytest

from space_id_common.exit_codes import describe

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / 'README.md'
DOCS = sorted((ROOT / 'docs').glob('*.md'))
PAGES = [README, *DOCS]


def test_the_readme_starts_with_make_demo_and_make_test_and_fits_on_a_page():
    text = README.read_text()
    commands = re.findall(r'^make (\w+)$', text, re.MULTILINE)
    assert commands[:2] == ['demo', 'test']
    assert len(text.splitlines()) <= 150


def test_the_readme_lists_every_exit_status_as_the_code_defines_it():
    rows = re.findall(r'^\| (\d+) \| (.+?) \|$', README.read_text(), re.MULTILINE)
    assert [(int(code), meaning) for code, meaning in rows] == [
        (code, meaning) for code, _, meaning in describe()]


@pytest.mark.parametrize('page', PAGES, ids=lambda p: p.name)
def test_no_issue_numbers_dates_or_session_history(page):
    text = page.read_text()
    assert not re.search(r'\bissue \d|\(issue|\b(this|last|earlier) (stop|session)\b', text,
                         re.IGNORECASE)
    months = 'January|February|March|April|May|June|July|August|September|October|' \
             'November|December'
    assert not re.search(rf'\b\d{{1,2}} ({months})\b|\b20\d\d-\d\d-\d\d\b', text)


def test_every_result_table_is_what_the_recorded_json_gives():
    """docs/tables.py renders every table from docs/results/*.json: none is missing, none
    was edited by hand (rendering again changes nothing)."""
    spec = importlib.util.spec_from_file_location('tables', ROOT / 'docs' / 'tables.py')
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    missing, changed = tables.render(write=False)
    assert missing == []
    assert sorted(p.name for p in changed) == []
    blocks = [name for page in DOCS for name in re.findall(r'<!-- table:(\w+) -->',
                                                           page.read_text())]
    assert sorted(blocks) == sorted(tables.TABLES)  # every table has its place


@pytest.mark.parametrize('page', PAGES, ids=lambda p: p.name)
def test_every_relative_link_resolves(page):
    for target in re.findall(r'\]\(([^)#:]+)(?:#[^)]*)?\)', page.read_text()):
        assert (page.parent / target).exists(), f'{page.name}: {target}'
