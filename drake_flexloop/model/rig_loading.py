"""Loading the rig parameters from a YAML file or text: :func:`load_rig`, :func:`load_rig_from_string`.

A file is read and parsed by the package's strict reader
(:mod:`drake_flexloop.model.strict_files`: a regular file of at most 1 MB,
UTF-8, no key given twice, bounded aliases, nesting and integers; Drake's
conventions for tags and ``_``-keys), merged onto the file it ``extends`` (if it names one), built into
:class:`~drake_flexloop.model.params.RigParams` by the strict loader
(:mod:`drake_flexloop.model.strict_yaml`) and checked across fields
(:mod:`drake_flexloop.model.rig_validation`), so that every problem is found
once, at load, and reported as a ``ValueError`` that names the file, the
dotted field path, the bad value and the valid range, e.g.::

    models/testbed.yaml: bodies.B1.link.EI = -39.3 is out of range; valid: (0, inf)
"""

from __future__ import annotations

import os
from pathlib import Path

from drake_flexloop.model.params import RigParams
from drake_flexloop.model.rig_validation import _check_rig
from drake_flexloop.model.strict_files import StrictFileError, load_yaml, read_text, shown
from drake_flexloop.model.strict_yaml import _build
from drake_flexloop.resources import default_rig_path

__all__ = ["DEFAULT_RIG_PATH", "EXTENDS_KEY", "load_rig", "load_rig_from_string"]

#: The rig of the paper, ``models/testbed.yaml`` at the repository root.
DEFAULT_RIG_PATH = default_rig_path()


#: The key of a rig file that names the file it amends (relative to its own folder).
EXTENDS_KEY = "extends"


def _deep_merge(base: dict, changes: dict) -> dict:
    """``base`` with ``changes`` applied: mappings merge key by key, anything else (lists too) replaces."""
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _rig_data(text: str, source: str, base_dir, seen: tuple) -> dict:
    """The YAML mapping of a rig file, with the file it ``extends`` merged underneath."""
    data = load_yaml(text, source=source, drake_tags=True, private=False)  # StrictYamlError names the source
    if not isinstance(data, dict) or EXTENDS_KEY not in data:
        return data
    data = dict(data)
    base = data.pop(EXTENDS_KEY)
    named = f"{source}: {EXTENDS_KEY} = {shown(base, 300)}"  # a path: shown whole up to 300 characters
    if not isinstance(base, str) or not base:
        raise ValueError(f"{named} is not a file name; valid: a rig file's path")
    if base_dir is None:
        raise ValueError(f"{named} needs the file's folder; valid: load it with load_rig(path)")
    try:
        base_path = (Path(base_dir) / base).resolve()
    except (OSError, RuntimeError):  # a symbolic link loop
        raise ValueError(f"{named} cannot be read (it is a symbolic link loop); valid: a rig file beside it") from None
    if base_path in seen:
        raise ValueError(f"{named} makes a cycle; valid: a file that does not extend this one")
    try:
        base_text = read_text(base_path, what="rig file", valid="a rig YAML file")
    except StrictFileError as err:
        raise ValueError(f"{named} cannot be read ({err.reason}); valid: a rig file beside it") from None
    base_data = _rig_data(base_text, str(base_path), base_path.parent, seen + (base_path,))
    if not isinstance(base_data, dict):
        got = "nothing (an empty file)" if base_data is None else f"a {type(base_data).__name__} {shown(base_data)}"
        raise ValueError(f"{named}: {base_path} holds {got} at the top level, not a mapping of rig settings; "
                         "valid: a rig file (a mapping, as models/testbed.yaml)")
    return _deep_merge(base_data, data)


def load_rig_from_string(text: str, *, source: str = "<string>", base_dir=None) -> RigParams:
    """Parse and validate rig parameters from YAML text.

    Top-level keys that start with ``_`` are dropped before validation
    (Drake's convention for YAML anchors and templates).

    Parameters
    ----------
    text : str
        YAML with the keys of :class:`RigParams` (see ``models/testbed.yaml``).
    source : str, optional
        Name of the text's origin, put at the start of error messages.
    base_dir : path, optional
        The folder against which an ``extends: <file>`` key is resolved. A
        file with that key amends the named file: its mappings are merged
        into the base key by key, its other values (lists too) replace the
        base's (``models/rig.yaml`` extends ``models/testbed.yaml`` so).

    Returns
    -------
    RigParams

    Raises
    ------
    ValueError
        On malformed YAML, a key given twice, aliases, nesting or an integer
        beyond the reader's bounds, a missing or unknown key, a wrong type, a
        list of the wrong length or a value out of range. The message reads
        ``"<source>: <dotted.path> = <value> ...; valid: <range>"``.
    """
    data = _rig_data(text, source, base_dir, ())
    try:
        params = _build(RigParams, data, "")
        _check_rig(params)
    except ValueError as err:
        raise ValueError(f"{source}: {err}") from None
    return params


def load_rig(path: str | os.PathLike[str] | None = None) -> RigParams:
    """Load and validate the rig parameters from a YAML file.

    Parameters
    ----------
    path : str or os.PathLike, optional
        The file; by default :data:`DEFAULT_RIG_PATH`, the paper's rig
        (``models/testbed.yaml`` of the repository).

    Returns
    -------
    RigParams

    Raises
    ------
    ValueError
        As :func:`load_rig_from_string`, with the file name in the message.
    StrictFileError
        (an ``OSError`` and a ``ValueError``) If the file cannot be read: missing,
        not a regular file (a FIFO, a device, a directory, a symbolic link
        loop), larger than :data:`~drake_flexloop.model.strict_files.MAX_FILE_BYTES`
        or not UTF-8; ``reason`` says which.
    """
    path = Path(DEFAULT_RIG_PATH if path is None else path)
    text = read_text(path, what="model file", valid="a rig YAML file")
    return load_rig_from_string(text, source=str(path), base_dir=path.resolve().parent)
