"""A small TOML writer for scenario data, with comments (what ``tomllib`` reads back, value for value).

Only what scenarios hold: tables, arrays of tables, strings, booleans,
integers, finite floats (written with ``repr``, so they read back bit for
bit), lists and inline tables inside lists.
"""

from __future__ import annotations

import json
import math
import re

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(key: str) -> str:
    """A key, bare where TOML allows it, else quoted."""
    return key if _BARE.match(key) else json.dumps(key, ensure_ascii=False)


def toml_value(value) -> str:
    """One value as TOML text.

    Raises:
        ValueError: For a non-finite float or a type TOML scenarios do not hold.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"TOML scenarios hold finite numbers only, got {value!r}")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise ValueError(f"cannot write a {type(value).__name__} to a TOML scenario")


def _is_table_list(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def dumps(data: dict, comments: dict | None = None, header: str = "") -> str:
    """TOML text of ``data``; ``comments`` maps dotted keys (``"plant.error.p"``, or a table ``"plant"``) to text.

    A comment is written as ``#`` lines above its key or table header;
    ``header`` opens the file.
    """
    comments = comments or {}
    lines: list[str] = [f"# {line}".rstrip() for line in header.splitlines()]

    def note(dotted: str) -> None:
        for line in comments.get(dotted, "").splitlines():
            lines.append(f"# {line}".rstrip())

    def table(node: dict, path: list[str]) -> None:
        plain = [(k, v) for k, v in node.items() if not isinstance(v, dict) and not _is_table_list(v)]
        for k, v in plain:
            note(".".join(path + [k]))
            lines.append(f"{toml_key(k)} = {toml_value(v)}")
        for k, v in node.items():
            sub = path + [k]
            name = ".".join(toml_key(p) for p in sub)
            if isinstance(v, dict):
                lines.append("")
                note(".".join(sub))
                lines.append(f"[{name}]")
                table(v, sub)
            elif _is_table_list(v):
                note(".".join(sub))
                for item in v:
                    lines.append("")
                    lines.append(f"[[{name}]]")
                    table(item, sub)

    table(data, [])
    return "\n".join(lines).strip("\n") + "\n"
