"""Where the shipped data files live: the rig file(s) of ``models/``, the
scenario files of ``diagrams/`` and the sweep files of ``sweeps/``.

In a source checkout they are the folders ``models/`` and ``diagrams/`` at
the top of the repository; in an installed wheel they are inside the
package, at ``drake_flexloop/data/models`` and ``drake_flexloop/data/diagrams``
(``pyproject.toml`` maps them there). The bottom layer of the package: it
imports nothing of it.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["DATA_KINDS", "data_dir", "default_rig_path"]

#: The folders of shipped data.
DATA_KINDS = ("models", "diagrams", "sweeps")

_PACKAGE_DIR = Path(__file__).resolve().parent


def data_dir(kind: str) -> Path:
    """The folder of shipped ``kind`` files ("models", "diagrams" or "sweeps").

    The installed copy (inside the package) is preferred; a source checkout
    falls back to the repository's top-level folder.
    """
    if kind not in DATA_KINDS:
        raise ValueError(f"kind = {kind!r} is not a data folder; valid: {', '.join(DATA_KINDS)}")
    for candidate in (_PACKAGE_DIR / "data" / kind, _PACKAGE_DIR.parent / kind):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"the package's {kind}/ folder is missing (looked in {_PACKAGE_DIR / 'data' / kind} and "
        f"{_PACKAGE_DIR.parent / kind}); reinstall drake_flexloop"
    )


def default_rig_path() -> Path:
    """The paper's rig file, ``models/testbed.yaml``."""
    return data_dir("models") / "testbed.yaml"
