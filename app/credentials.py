"""Checks of the secrets the settings hold (the operator token, the client API keys) and the reading of
a keys file. Below :mod:`app.settings`, which calls them from its validators; no message repeats a
secret."""

from __future__ import annotations

from pathlib import Path

TOKEN_HINT = "python -c 'import secrets; print(secrets.token_urlsafe(32))'"


def check_secret(value: str, name: str, hint: str = "") -> None:
    """A token or key must be something a client can send in a header: printable ASCII, no spaces.
    Raises ValueError naming ``name`` (the variable, or where in a file), never the value."""
    if not value.strip():
        raise ValueError(f"{name} is empty or blank" + (f"; {hint}" if hint else ""))
    if not all(0x21 <= ord(c) <= 0x7E for c in value):
        raise ValueError(f"{name} has a space or a character outside printable ASCII, which an HTTP header cannot "
                         f"carry; make one with {TOKEN_HINT}")


def read_keys_file(path: Path) -> tuple[str, ...]:
    """The keys of ``TW_API_KEYS_FILE``: one a line; blank lines and lines starting with ``#`` are skipped.
    A missing or unreadable file, or one without a key, is refused."""
    if not path.is_file():
        raise ValueError(f"TW_API_KEYS_FILE {str(path)!r} is not a file")
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:  # the exception's text could quote the file: only its type
        raise ValueError(f"TW_API_KEYS_FILE {str(path)!r} cannot be read ({type(exc).__name__})") from None
    keys = []
    for n, line in enumerate(lines, 1):
        key = line.strip()
        if key and not key.startswith("#"):
            check_secret(key, f"the key on line {n} of TW_API_KEYS_FILE {str(path)!r}")
            keys.append(key)
    if not keys:
        raise ValueError(f"TW_API_KEYS_FILE {str(path)!r} holds no key (one a line; blank lines and # comments "
                         "are skipped)")
    return tuple(keys)
