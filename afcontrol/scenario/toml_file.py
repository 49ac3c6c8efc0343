"""Reading a scenario or sweep file: one loader, with the limits that keep hostile files harmless.

A file is read only if it is a regular file of at most :data:`MAX_FILE_BYTES`
bytes of UTF-8 text that parses as TOML; the parsed data may nest at most
:data:`MAX_DEPTH` tables/lists deep, hold no string longer than
:data:`MAX_TEXT` characters and no integer beyond TOML's 64 bits. Each failure is one :class:`ConfigError` line
naming the file.
"""

from __future__ import annotations

import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from afcontrol.errors import ConfigError

#: Largest scenario or sweep file read (bytes).
MAX_FILE_BYTES = 4 * 2**20
#: Deepest nesting of tables and lists in a scenario or sweep.
MAX_DEPTH = 32
#: Longest string value or key (characters).
MAX_TEXT = 10_000
#: TOML integers are 64-bit signed.
INT_MIN, INT_MAX = -2**63, 2**63 - 1


def read_toml(path, kind: str) -> dict:
    """Parse the TOML file ``path`` (a ``kind`` file: "scenario" or "sweep") and check its data.

    Raises:
        ConfigError: Not found, not a regular file, too large, not UTF-8, not
            TOML, nested too deep, or a string too long.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{kind} file not found: {str(p)!r}")
    try:
        with open(p, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the {kind} file: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(f"{p}: a {kind} file is at most {MAX_FILE_BYTES // 2**20} MiB; this one is larger "
                          f"(long data belongs in a CSV trajectory file)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: a {kind} file must be UTF-8 text; byte 0x{raw[exc.start]:02x} at offset "
                          f"{exc.start} is not UTF-8 (binary, UTF-16 or Latin-1?): save it as UTF-8") from None
    data = loads_toml(text, str(p))
    check_data(data, str(p))
    return data


def loads_toml(text: str, origin: str) -> dict:
    """Parse TOML text; syntax errors and runaway nesting become one :class:`ConfigError` line."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{origin}: invalid TOML: {exc}") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"{origin}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{origin}: invalid TOML: tables or lists nested deeper than Python can parse "
                          f"(at most {MAX_DEPTH} levels are allowed)") from None


def check_data(data, origin: str) -> None:
    """Raise :class:`ConfigError` if ``data`` nests deeper than :data:`MAX_DEPTH` or holds a string or key
    longer than :data:`MAX_TEXT` characters. Iterative: any depth is checked without recursion."""
    stack = [(data, "", 0)]
    while stack:
        value, key, depth = stack.pop()
        if isinstance(value, str):
            if len(value) > MAX_TEXT:
                raise ConfigError(f"{origin}: {key or 'a value'} is {len(value)} characters long; text values are "
                                  f"limited to {MAX_TEXT} characters")
            continue
        if isinstance(value, int) and not isinstance(value, bool) and not INT_MIN <= value <= INT_MAX:
            raise ConfigError(f"{origin}: {key or 'a value'} = {_short_int(value)} is beyond TOML's 64-bit integers "
                              f"({INT_MIN} to {INT_MAX})")
        if not isinstance(value, (dict, list)):
            continue
        if depth >= MAX_DEPTH:
            where = key if len(key) <= 60 else key[:60] + "..."
            raise ConfigError(f"{origin}: {where or 'the data'} nests tables or lists more than {MAX_DEPTH} levels "
                              f"deep")
        if isinstance(value, dict):
            for k, v in value.items():
                if isinstance(k, str) and len(k) > MAX_TEXT:
                    raise ConfigError(f"{origin}: a key of {len(k)} characters (at {key or 'the top level'}); "
                                      f"keys are limited to {MAX_TEXT} characters")
                stack.append((v, f"{key}.{k}" if key else str(k), depth + 1))
        else:
            for i, v in enumerate(value):
                stack.append((v, f"{key}[{i}]", depth + 1))


def _short_int(value: int) -> str:
    digits = len(str(abs(value))) if abs(value) < 10**4000 else 4000
    return str(value) if digits <= 30 else f"an integer of {digits} digits"
