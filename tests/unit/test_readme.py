"""The README is the front door: its quick start is what CI runs, it stays short, and
every link of it and of ``docs/`` leads somewhere."""

from __future__ import annotations

import re
from pathlib import Path

from tests.conftest import OPT_IN_MARKERS

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
MAX_README_LINES = 200
# Links to pages another change is writing now; drop an entry once its page exists.
PENDING: set[Path] = set()


def _readme_commands() -> list[str]:
    text = README.read_text()
    quick_start = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [block.strip() for block in re.findall(r"```sh\n(.*?)```", quick_start, re.S)]


def test_quick_start_is_two_commands_install_and_run_then_test():
    install_and_run, test = _readme_commands()
    assert "pip install" in install_and_run and "anicov run" in install_and_run
    assert "'.[test]'" in test and "pytest" in test


def test_ci_runs_the_readme_test_command_verbatim():
    _, test = _readme_commands()
    ci_lines = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test in ci_lines


def test_ci_runs_by_marker_every_suite_the_default_run_leaves_out():
    ci = (ROOT / ".ci" / "run").read_text()
    expressions = re.findall(r'pytest[^\n]* -m (?:"([^"]+)"|(\w+))', ci)
    selecting = re.sub(r"\bnot \w+", "", " ".join(" ".join(pair) for pair in expressions))
    assert set(OPT_IN_MARKERS) <= set(re.findall(r"\w+", selecting)) - {"and", "or"}


def test_the_quick_start_scenario_ships_with_the_package():
    install_and_run, _ = _readme_commands()
    scenario = install_and_run.split("anicov run", 1)[1].split()[0]
    assert (ROOT / "deploy" / "scenarios" / f"{scenario}.toml").is_file()


def test_the_readme_reads_in_five_minutes():
    lines = len(README.read_text().splitlines())
    assert lines <= MAX_README_LINES, f"README.md has {lines} lines; move reference to docs/"


def _prose(text: str) -> str:
    """``text`` without its fenced code blocks (a ``# comment`` there is no heading)."""
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


def _anchors(path: Path) -> set[str]:
    """GitHub's heading anchors of a Markdown file."""
    anchors: set[str] = set()
    for heading in re.findall(r"^#{1,6} (.+)$", _prose(path.read_text()), re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        anchor, count = slug, 0
        while anchor in anchors:
            count += 1
            anchor = f"{slug}-{count}"
        anchors.add(anchor)
    return anchors


def _links(path: Path) -> list[str]:
    """The targets of the Markdown links of a file, outside code blocks and spans."""
    text = re.sub(r"`[^`\n]*`", "", _prose(path.read_text()))
    return re.findall(r"\]\(([^)\s]+)\)", text)


def test_every_relative_link_of_the_readme_and_the_docs_resolves():
    broken = []
    for page in [README, *sorted((ROOT / "docs").glob("*.md"))]:
        for link in _links(page):
            if re.match(r"[a-z]+:", link):
                continue  # https:, mailto:
            target, _, anchor = link.partition("#")
            path = (page.parent / target).resolve() if target else page
            if path in PENDING and not path.exists():
                continue
            if not path.exists():
                broken.append(f"{page.name}: {link} (no such file)")
            elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
                broken.append(f"{page.name}: {link} (no such heading)")
    assert broken == []


def test_the_readme_links_every_page_of_the_docs():
    linked = {(ROOT / link.partition("#")[0]).resolve() for link in _links(README)}
    assert sorted(p.name for p in (ROOT / "docs").glob("*.md") if p not in linked) == []
