"""The one reader of the package's YAML input files (model files and their ``extends:`` chain, scenarios,
sweeps): bounded, strict, and with errors that name the file.

:func:`read_text` reads a file only if it is a regular file of at most
:data:`MAX_FILE_BYTES` (a FIFO, ``/dev/zero``, a directory or a symbolic
link loop is refused at once, without reading) and decodes it as UTF-8,
naming the byte offset of a bad byte. :func:`load_yaml` parses YAML text with
PyYAML's safe loader, made strict:

* a key given twice in one mapping, at any depth, is an error naming the key
  and both lines (YAML merge keys ``<<`` still merge, their keys overridable);
* alias expansion is bounded: the document's nodes, each alias counted with
  every node it stands for, are at most :data:`MAX_NODES` (a "billion laughs"
  file of nested aliases is refused at once, in small memory);
* nesting is at most :data:`MAX_DEPTH` levels (aliases expanded);
* an integer has at most :data:`MAX_INT_DIGITS` digits;
* a top-level key is a string.

Every error is a :class:`StrictFileError` (reading) or a
:class:`StrictYamlError` (the text), both ``ValueError``, whose message names
the file. :func:`shown` cuts a value to :data:`MAX_SHOWN_CHARS` characters
for a message, so that no error line carries a whole file.
"""

from __future__ import annotations

import errno
import os
import reprlib
import stat
from typing import Any

import yaml
from yaml.nodes import MappingNode, ScalarNode, SequenceNode

__all__ = ["MAX_FILE_BYTES", "MAX_NODES", "MAX_DEPTH", "MAX_INT_DIGITS", "MAX_SHOWN_CHARS", "StrictFileError",
           "StrictYamlError", "read_text", "load_yaml", "shown", "cut_text"]

#: The largest input file read, in bytes (1 MB; the shipped files are a few kB).
MAX_FILE_BYTES = 1_000_000
#: The most nodes a YAML document may stand for, an alias counted with all the nodes it repeats.
MAX_NODES = 1_000_000
#: The deepest nesting of mappings and lists, aliases expanded.
MAX_DEPTH = 64
#: The most digits of an integer (2**63 has 19).
MAX_INT_DIGITS = 30
#: The most characters of a value shown in an error message.
MAX_SHOWN_CHARS = 80


class StrictFileError(OSError, ValueError):
    """A file that cannot be read as a YAML input: ``path``, ``reason`` (what is wrong) and ``valid``.

    Both an ``OSError`` and a ``ValueError``; ``str()`` is
    ``"<path>: cannot read <what>: <reason>; valid: <valid>"``.
    """

    def __init__(self, path: str, what: str, reason: str, valid: str):
        self.path, self.what, self.reason, self.valid = str(path), what, reason, valid
        super().__init__(f"{path}: cannot read {what}: {reason}; valid: {valid}")

    def __str__(self) -> str:
        return f"{self.path}: cannot read {self.what}: {self.reason}; valid: {self.valid}"


class StrictYamlError(ValueError):
    """YAML text that the strict loader refuses; the message names the source and, where known, the line."""


_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 10
_REPR.maxstring = _REPR.maxother = _REPR.maxlong = MAX_SHOWN_CHARS


def cut_text(text: str, limit: int = MAX_SHOWN_CHARS) -> str:
    """``text`` if at most ``limit`` characters, else its first ``limit`` and ``... (<n> characters)``."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def shown(value: Any, limit: int = MAX_SHOWN_CHARS) -> str:
    """``repr(value)`` cut to about ``limit`` characters (a longer one ends ``... (<n> characters)``).

    Cheap for any value: a long string or a large container is not
    represented whole before it is cut.
    """
    if isinstance(value, str):
        if len(value) <= limit:
            return repr(value)
        return f"{value[:limit]!r}... ({len(value)} characters)"
    if isinstance(value, (list, tuple, dict, set, frozenset)):
        text = _REPR.repr(value)
    else:
        try:
            text = repr(value)
        except ValueError:  # an integer beyond Python's digit limit for str()
            return f"<an integer of {value.bit_length()} bits>"
    return cut_text(text, limit)


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def read_text(path, *, what: str = "file", valid: str = "a YAML file") -> str:
    """The text of the file ``path``, read strictly; :class:`StrictFileError` naming it otherwise.

    The file must be a regular file (it is opened without blocking, so a FIFO
    is refused, not waited on) of at most :data:`MAX_FILE_BYTES` bytes, in
    UTF-8. ``what`` names the file's kind in the message ("model file",
    "scenario file"); ``valid`` says what is expected.
    """
    p = os.fspath(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as err:
        reason = ("it is a symbolic link loop" if err.errno == errno.ELOOP
                  else err.strerror or str(err))
        raise StrictFileError(p, what, reason, valid) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise StrictFileError(p, what, f"it is {_kind(st.st_mode)}", valid)
        if st.st_size > MAX_FILE_BYTES:
            raise StrictFileError(p, what, f"it has {st.st_size} bytes, more than the bound of {MAX_FILE_BYTES} "
                                           "(strict_files.MAX_FILE_BYTES)", f"{valid} of at most 1 MB")
        chunks, size = [], 0
        while size <= MAX_FILE_BYTES:
            chunk = os.read(fd, MAX_FILE_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > MAX_FILE_BYTES:  # it grew while read, or its size was not told (a /proc file)
            raise StrictFileError(p, what, f"it has more than the bound of {MAX_FILE_BYTES} bytes "
                                           "(strict_files.MAX_FILE_BYTES)", f"{valid} of at most 1 MB")
    except OSError as err:
        if isinstance(err, StrictFileError):
            raise
        raise StrictFileError(p, what, err.strerror or str(err), valid) from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise StrictFileError(p, what, f"it is not a text file (byte 0x{data[err.start]:02x} at offset "
                                       f"{err.start} is not UTF-8)", valid) from None


class _Refused(yaml.YAMLError):
    """Raised inside the loader; :func:`load_yaml` turns it into a StrictYamlError naming the source."""

    def __init__(self, mark, message: str):
        super().__init__(message)
        self.line = None if mark is None else mark.line + 1
        self.message = message


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader with a nesting bound at composition, no duplicate key and bounded integers."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        """Compose one node; refuse nesting beyond :data:`MAX_DEPTH` before going deeper."""
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _Refused(self.peek_event().start_mark,
                               f"nested deeper than {MAX_DEPTH} levels; valid: at most {MAX_DEPTH} "
                               "(strict_files.MAX_DEPTH)")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        """A mapping; a key given twice among the mapping's own keys is refused, naming both lines."""
        if isinstance(node, MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: the safe loader reports it
                    continue
                line = key_node.start_mark.line + 1
                if first is not None:
                    raise _Refused(key_node.start_mark, f"key {shown(key)} is given twice (lines {first} and {line});"
                                                        " valid: each key once in a mapping")
                seen[key] = line
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node):
        """An integer of at most :data:`MAX_INT_DIGITS` digits."""
        text = self.construct_scalar(node)
        if len(text.replace("_", "").lstrip("+-")) > MAX_INT_DIGITS:
            raise _Refused(node.start_mark, f"an integer of {len(text)} characters ({shown(text, 20)}); valid: at "
                                            f"most {MAX_INT_DIGITS} digits (strict_files.MAX_INT_DIGITS)")
        return super().construct_yaml_int(node)


_StrictLoader.add_constructor("tag:yaml.org,2002:int", _StrictLoader.construct_yaml_int)


class _StrictDrakeLoader(_StrictLoader):
    """:class:`_StrictLoader` with Drake's variant tags: ``!Name {…}`` is the mapping plus ``_tag: "!Name"``
    (as ``pydrake.common.yaml.yaml_load_data`` reads them)."""


def _variant(loader, tag, node):
    if not isinstance(node, MappingNode):
        raise _Refused(node.start_mark, f"the tag {shown(tag)} is on a {node.id}; valid: a tag on a mapping")
    result = loader.construct_mapping(node)
    result["_tag"] = tag
    return result


_StrictDrakeLoader.add_multi_constructor("", _variant)


def _expanded(node, memo: dict, level: int, path: set) -> int:
    """The number of nodes ``node`` stands for (aliases expanded), capped just above MAX_NODES;
    _Refused on nesting beyond MAX_DEPTH or a node that contains itself."""
    key = id(node)
    if key in memo:
        size, height = memo[key]
        if level + height > MAX_DEPTH:
            raise _Refused(node.start_mark, f"nested deeper than {MAX_DEPTH} levels once its aliases are expanded; "
                                            f"valid: at most {MAX_DEPTH} (strict_files.MAX_DEPTH)")
        return size
    if level > MAX_DEPTH:
        raise _Refused(node.start_mark, f"nested deeper than {MAX_DEPTH} levels once its aliases are expanded; valid: "
                                        f"at most {MAX_DEPTH} (strict_files.MAX_DEPTH)")
    if isinstance(node, ScalarNode):
        memo[key] = (1, 0)
        return 1
    if key in path:
        raise _Refused(node.start_mark, "an alias refers to a node that contains it (a cycle); valid: aliases of "
                                        "other nodes")
    path.add(key)
    children = ([c for pair in node.value for c in pair] if isinstance(node, MappingNode)
                else list(node.value) if isinstance(node, SequenceNode) else [])
    size, height = 1, 0
    for child in children:
        size = min(size + _expanded(child, memo, level + 1, path), MAX_NODES + 1)
        height = max(height, 1 + memo[id(child)][1])
        if size > MAX_NODES:
            raise _Refused(child.start_mark, f"its aliases expand to more than {MAX_NODES} nodes; valid: at most "
                                             f"{MAX_NODES} (strict_files.MAX_NODES): fewer or shallower aliases")
    path.discard(key)
    memo[key] = (size, height)
    return size


def load_yaml(text: str, *, source: str = "<string>", drake_tags: bool = False, private: bool = True) -> Any:
    """The data of the YAML ``text`` (dicts, lists, scalars), loaded strictly (module docstring).

    ``source`` names the text in messages. With ``drake_tags``, a tag on a
    mapping is kept as its ``_tag`` key (Drake's variant convention) and an
    unknown tag is not an error; without it, as PyYAML's ``safe_load``. With
    ``private=False`` top-level keys starting with ``_`` (Drake's anchors
    and templates) are dropped. Raises :class:`StrictYamlError`.
    """
    loader = (_StrictDrakeLoader if drake_tags else _StrictLoader)(text)
    try:
        root = loader.get_single_node()
        if root is None:
            return None
        _expanded(root, {}, 0, set())
        if isinstance(root, MappingNode):
            for key_node, _ in root.value:
                if key_node.tag in ("tag:yaml.org,2002:merge", "tag:yaml.org,2002:str"):
                    continue
                what = (f"{shown(key_node.value)} ({key_node.tag.rsplit(':', 1)[-1]})"
                        if isinstance(key_node, ScalarNode) else f"a {key_node.id}")
                raise _Refused(key_node.start_mark, f"the top-level key {what} is not a name; valid: a string key "
                                                    "(a setting's name)")
        data = loader.construct_document(root)
    except _Refused as err:
        where = f"line {err.line}: " if err.line is not None else ""
        raise StrictYamlError(f"{source}: {where}{err.message}") from None
    except yaml.YAMLError as err:
        parts = [line.strip() for line in str(err).splitlines()]
        message = " ".join(p for p in parts if p and set(p) != {"^"})
        raise StrictYamlError(f"{source}: malformed YAML: {cut_text(message, 300)}") from None
    except RecursionError:
        raise StrictYamlError(f"{source}: nested too deep; valid: at most {MAX_DEPTH} levels") from None
    finally:
        loader.dispose()
    if not private and isinstance(data, dict):
        data = {k: v for k, v in data.items() if not k.startswith("_")}
    return data
