"""Where the built-in aircraft models and scenarios live, installed or in a source checkout."""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """Return the folder of built-in ``models`` or ``scenarios``.

    A wheel carries them in ``avoidopt/_data/<name>``; an editable install or a source
    checkout has them at the repository's top level.
    """
    installed = _PACKAGE / "_data" / name
    if installed.is_dir():
        return installed
    return _PACKAGE.parent / name


def builtin_scenario(name: str) -> Path | None:
    """Return the path of the built-in scenario called ``name`` (stem or file name), if any."""
    folder = data_dir("scenarios")
    for candidate in (folder / name, folder / f"{name}.yaml"):
        if candidate.is_file():
            return candidate
    return None
