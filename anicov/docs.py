"""The generated parts of ``docs/``: ``python -m anicov.docs`` writes them, ``--check`` compares.

One source per schema. The wire messages' fields are the fields of their dataclasses
(:mod:`anicov.wire.messages`), each documented in its class's numpydoc ``Parameters``;
``docs/wire.md`` shows them as tables between the markers :data:`BEGIN` and :data:`END`,
made here from those docstrings. A field without a docstring entry, or an entry without a
field, is an error, so a field cannot reach the wire undocumented
(``tests/unit/test_docs.py`` also fails while the committed tables differ from these).

The file formats (case, study and scenario files, process configs) are documented by hand
next to their prose; ``tests/unit/test_docs.py`` checks those tables against what the
validators accept.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import re
import sys
from pathlib import Path

from anicov.wire.messages import MESSAGE_TYPES

ROOT = Path(__file__).resolve().parents[1]
WIRE_DOC = ROOT / "docs" / "wire.md"
BEGIN = "<!-- begin generated: wire messages (python -m anicov.docs) -->"
END = "<!-- end generated -->"

_ROLE = re.compile(r":\w+:`(~?)([\w.]+)`")
_ENTRY = re.compile(r"^(\S[^:]*?) : (.+)$")


def _markdown(text: str) -> str:
    """Markdown for reST inline markup in ``text``: ``x`` -> `x`, :class:`~a.b.C` -> `C`."""
    text = _ROLE.sub(
        lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`", text
    )
    return text.replace("``", "`")


def _wire_type(doc_type: str) -> str:
    """A numpydoc parameter type as it travels in msgpack."""
    text = re.sub(r",? or None$|, optional$", "", doc_type.strip())
    text = text.replace("array_like of", "list of").replace("tuple of", "list of")
    return text.replace("dict of", "map of")


def parameters(cls: type) -> tuple[str, list[tuple[list[str], str, str]]]:
    """(text before ``Parameters``, [(names, type, description), ...]) of a class docstring."""
    doc = inspect.getdoc(cls) or ""
    head, _, body = doc.partition("\nParameters\n----------\n")
    if not body:
        raise ValueError(f"{cls.__name__}: the docstring has no Parameters section")
    entries: list[tuple[list[str], str, list[str]]] = []
    for line in body.splitlines():
        match = _ENTRY.match(line)
        if match:
            names = [name.strip() for name in match.group(1).split(",")]
            entries.append((names, match.group(2), []))
        elif line.startswith("    ") and entries:
            entries[-1][2].append(line.strip())
        elif line.strip():
            raise ValueError(f"{cls.__name__}: cannot read the Parameters line {line!r}")
    return head.strip(), [(names, kind, " ".join(text)) for names, kind, text in entries]


def _required(field: dataclasses.Field) -> str:
    """``yes``, or ``no`` with the default that an absent field takes (JSON notation)."""
    if field.default is not dataclasses.MISSING:
        default = field.default
    elif field.default_factory is not dataclasses.MISSING:
        default = field.default_factory()
    else:
        return "yes"
    return "no" if default is None else f"no, default `{json.dumps(default)}`"


def message_table(cls: type) -> str:
    """The Markdown section of one message type: its summary and its field table."""
    head, entries = parameters(cls)
    fields = {field.name: field for field in dataclasses.fields(cls)}
    documented = [name for names, _, _ in entries for name in names]
    missing = [name for name in fields if name not in documented]
    extra = [name for name in documented if name not in fields]
    if missing or extra or len(set(documented)) != len(documented):
        raise ValueError(
            f"{cls.__name__}: fields without a Parameters entry {missing}, "
            f"entries without a field {extra} (or an entry given twice)"
        )
    order = {name: i for i, name in enumerate(fields)}
    lines = [f"### `{cls.KIND}`: {cls.__name__}", ""]
    for paragraph in _markdown(head).split("\n\n"):
        lines += [" ".join(paragraph.split()), ""]
    lines += ["| field | type | required | meaning |", "|---|---|---|---|"]
    for names, kind, text in sorted(entries, key=lambda entry: order[entry[0][0]]):
        required = {_required(fields[name]) for name in names}
        if len(required) != 1:
            raise ValueError(f"{cls.__name__}: {names} share an entry but not a default")
        cells = [
            ", ".join(f"`{name}`" for name in names),
            _markdown(_wire_type(kind)),
            required.pop(),
            _markdown(text),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def wire_messages() -> str:
    """Every message type's section, in the order of :data:`MESSAGE_TYPES`."""
    return "\n\n".join(message_table(cls) for cls in MESSAGE_TYPES.values())


def updated(text: str) -> str:
    """``text`` (docs/wire.md) with the part between :data:`BEGIN` and :data:`END` rebuilt."""
    before, begin, rest = text.partition(BEGIN)
    _, end, after = rest.partition(END)
    if not begin or not end:
        raise ValueError(f"{WIRE_DOC}: expected the markers {BEGIN!r} and {END!r}")
    return f"{before}{BEGIN}\n\n{wire_messages()}\n\n{END}{after}"


def main(argv: list[str] | None = None) -> int:
    """Rewrite the generated part of docs/wire.md from ``argv``'s flags; the exit code.

    With ``--check``, writes nothing and returns 1 if the file is out of date (0 if not);
    otherwise writes the file if it changed and returns 0.
    """
    parser = argparse.ArgumentParser(
        prog="python -m anicov.docs", description=__doc__.split("\n", 1)[0]
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="exit 1 if docs/wire.md differs from what would be written",
    )
    args = parser.parse_args(argv)
    text = WIRE_DOC.read_text(encoding="utf-8")
    new = updated(text)
    if args.check:
        if new != text:
            print(f"{WIRE_DOC} is out of date: run python -m anicov.docs", file=sys.stderr)
            return 1
        return 0
    if new != text:
        WIRE_DOC.write_text(new, encoding="utf-8")
        print(f"wrote {WIRE_DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
