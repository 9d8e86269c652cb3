"""The README's command synopsis and the guide's command table list every command of the parser, and no other.

The commands are read from :func:`drake_flexloop.cli.build_parser`; the
README's list is the ``drake-flexloop COMMAND ...`` lines of the code block
of its section "Command line", the guide's the first column of the table of
its section "4. The command line". A command added to the parser and not to
both documents (or renamed, or removed from the parser only) fails here.
"""

import argparse
import re
from pathlib import Path

import pytest

from drake_flexloop.cli import build_parser

REPO_ROOT = Path(__file__).resolve().parents[2]


def parser_commands() -> set[str]:
    """The subcommands of ``drake-flexloop``, as the parser knows them."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return set(sub.choices)


def section(text: str, heading: str) -> str:
    """The body of the Markdown section ``heading`` (a whole heading line), up to the next heading of its level
    or above."""
    lines = text.splitlines()
    start = lines.index(heading)
    level = len(heading) - len(heading.lstrip("#"))
    end = next((i for i in range(start + 1, len(lines))
                if (m := re.match(r"(#+) ", lines[i])) and len(m.group(1)) <= level), len(lines))
    return "\n".join(lines[start + 1:end])


def readme_commands(text: str) -> list[str]:
    """The commands of the README's synopsis: the first code block of "## Command line", one
    ``drake-flexloop COMMAND ...`` line each (continuation lines are indented)."""
    body = section(text, "## Command line")
    block = re.search(r"^```\n(.*?)^```", body, re.S | re.M)
    assert block, "README.md, section 'Command line': no code block with the command synopsis"
    return re.findall(r"^drake-flexloop ([a-z][a-z-]*)", block.group(1), re.M)


def guide_commands(text: str) -> list[str]:
    """The commands of the guide's table in "## 4. The command line": the first cell of each row, ``COMMAND``
    followed by its options, in backquotes."""
    body = section(text, "## 4. The command line")
    return re.findall(r"^\| `([a-z][a-z-]*)[ `]", body, re.M)


@pytest.mark.parametrize("doc, read", [("README.md", readme_commands), ("docs/guide.md", guide_commands)],
                         ids=["README", "guide"])
def test_the_documents_list_every_command(doc, read):
    listed = read((REPO_ROOT / doc).read_text(encoding="utf-8"))
    commands = parser_commands()
    missing = sorted(commands - set(listed))
    unknown = sorted(set(listed) - commands)
    assert not missing, f"{doc} does not list the command(s) {missing} of drake-flexloop"
    assert not unknown, f"{doc} lists {unknown}, which drake-flexloop has no command for"
    twice = sorted({c for c in listed if listed.count(c) > 1})
    assert not twice, f"{doc} lists {twice} more than once"

