"""The README starts with the two set-up commands and carries the generated topic table."""
from pathlib import Path

from morpho_msgs_py.topics import markdown_table

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_opens_with_the_two_commands():
    lines = [l for l in README.read_text().splitlines() if l.strip()]
    block = lines[lines.index("```sh") + 1: lines.index("```sh") + 3]
    assert block[0].startswith("make demo") and block[1].startswith("make test")


def test_readme_topic_table_matches_the_contract():
    assert markdown_table() in README.read_text()
