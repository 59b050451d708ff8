"""A bounded YAML reader: plain data from a file, with caps on everything an attacker controls.

Scene files come from other tools and other people, so reading one must not run code, hang,
or take unbounded memory. :func:`read_yaml` returns the file's single document as plain
Python data (``dict``, ``list``, ``str``, ``int``, ``float``, ``bool``, ``None``) and raises
:class:`~planner.errors.ProblemFileError` with the file, the key path of the offending value
(``world.collision_objects[3].primitives[0]``) and its line otherwise:

- **size**: at most ``max_bytes`` bytes (the file's size is checked before it is read);
  UTF-8 text;
- **no code**: only the YAML core tags (null, bool, int, float, str, sequences and
  mappings); a ``!!python/...`` tag, ``!!set``, ``!!binary`` or any other explicit tag is
  refused, and a plain scalar that YAML 1.1 would read as a timestamp stays a string;
- **alias expansion**: an alias (``*a``) stands for the whole node it names, so nested
  aliases describe a tree exponentially larger than the text ("billion laughs": nine
  aliases to nine aliases to ... make 10⁹ nodes from a kilobyte). PyYAML shares the
  repeated objects, but whoever walks the result (a checker, a copy, a writer) pays the
  expanded size. The reader counts the **expanded** nodes, each alias weighing the size of
  the node it names, and stops at ``max_nodes``; so any walk of the result is bounded
  too. Recursive aliases (a node containing an alias to itself) and YAML merge keys
  (``<<``, left as an ordinary key) are not expanded;
- **depth** of nesting at most ``max_depth``; **length** of each sequence or mapping at most
  ``item_caps[key]`` (by the key that holds it) or ``max_items``, checked as the items
  arrive, so a file listing 10⁶ objects is refused after the cap's worth of them;
- a plain scalar that YAML 1.1 leaves a string but YAML 1.2 (and yaml-cpp, MoveIt's reader)
  reads as a number, such as ``1e-3`` or ``2E5``, is a float;
- duplicate keys, non-scalar keys and more than one document are refused; an integer of
  more digits than Python converts (4300 by default) is refused.

The events come from libyaml's parser (PyYAML's ``CSafeLoader``) when PyYAML was built with
it, else from PyYAML's pure-Python parser; the data is built here from the events, so no
PyYAML node graph (hundreds of bytes per node) is ever held.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from typing import NoReturn

import yaml

from planner._checks import as_path, file_problem, show
from planner.errors import ProblemFileError

__all__ = ["read_yaml", "key_text", "MAX_YAML_BYTES", "MAX_YAML_NODES", "MAX_YAML_DEPTH", "MAX_YAML_ITEMS"]

#: Largest file read [bytes]: a scene of ~10⁵ primitives, or a mesh of ~10⁵ triangles inline.
MAX_YAML_BYTES = 50_000_000
#: Most nodes (scalars, sequences, mappings, keys counted) after expanding aliases: a bound on
#: the data's size (a few hundred MB of Python objects at most) and on any walk over it.
MAX_YAML_NODES = 5_000_000
#: Deepest nesting of sequences and mappings (a PlanningScene nests 8 deep).
MAX_YAML_DEPTH = 64
#: Longest sequence or mapping, unless ``item_caps`` names its key.
MAX_YAML_ITEMS = 100_000

_CORE = "tag:yaml.org,2002:"
_SCALAR_TAGS = frozenset(_CORE + t for t in ("null", "bool", "int", "float", "str"))
_SEQ_TAGS = frozenset((None, "!", _CORE + "seq"))
_MAP_TAGS = frozenset((None, "!", _CORE + "map"))
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
# YAML 1.2 core schema floats that YAML 1.1's resolver leaves as strings (no dot, or an
# exponent without a sign): 1e-3, 2E5, 1.5e3.
_FLOAT_12 = re.compile(r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?")


def _tag(tag: str) -> str:
    """Return a YAML tag as printed in a message: the core tags by their short name, cut."""
    short = "!!" + tag[len(_CORE) :] if tag.startswith(_CORE) else tag
    return repr(short if len(short) <= 60 else short[:57] + "...")


def key_text(key) -> str:
    """Return a mapping key as printed in a key path: itself when short and printable, else escaped, cut."""
    if isinstance(key, str) and key.isprintable() and 0 < len(key) <= 80:
        return key
    text = repr(key)
    return text if len(text) <= 80 else text[:77] + "..."


class _Frame:
    """One open sequence or mapping: its container, key, anchor and expanded size so far."""

    __slots__ = ("data", "is_map", "key", "anchor", "start", "cap", "label")

    def __init__(self, data, is_map: bool, anchor, start: int, cap: int, label: str):
        self.data = data
        self.is_map = is_map
        self.key = _NO_KEY  # a mapping's key waiting for its value
        self.anchor = anchor
        self.start = start  # expanded node count when the container opened
        self.cap = cap
        self.label = label  # the key that holds this container ("" for the root)


_NO_KEY = object()


class _Builder:
    """Plain data from parser events, counting expanded nodes (see the module docstring)."""

    def __init__(self, path: str, loader, *, max_nodes: int, max_depth: int, max_items: int, item_caps):
        self.path, self.loader = path, loader
        self.max_nodes, self.max_depth, self.max_items = max_nodes, max_depth, max_items
        self.item_caps = dict(item_caps or {})
        self.stack: list[_Frame] = []
        self.anchors: dict[str, tuple[object, int]] = {}  # anchor → (data, expanded size)
        self.open_anchors: set[str] = set()
        self.nodes = 0
        self.line = 0

    def where(self) -> str:
        """Return the key path of the value being read, e.g. ``world.objects[3].id``."""
        out = ""
        for frame in self.stack:
            if frame.is_map:
                if frame.key is not _NO_KEY:
                    out += ("." if out else "") + key_text(frame.key)
            else:
                out += f"[{len(frame.data)}]"
        if len(out) > 120:
            out = "..." + out[-117:]
        return out or "the top level"

    def fail(self, reason: str) -> NoReturn:
        key = self.where()
        raise ProblemFileError(f"{self.path}: {key} (line {self.line}): {reason}", path=self.path, key=key)

    def count(self, weight: int) -> None:
        self.nodes += weight
        if self.nodes > self.max_nodes:
            self.fail(f"more than {self.max_nodes} YAML nodes (aliases expanded): not a scene file")

    def scalar(self, event) -> object:
        tag = event.tag
        if tag is None or tag == "!":
            tag = self.loader.resolve(yaml.ScalarNode, event.value, event.implicit)
            if tag == _CORE + "str" and event.implicit[0] and _FLOAT_12.fullmatch(event.value):
                return float(event.value)
            if tag not in _SCALAR_TAGS:  # a YAML 1.1 timestamp, merge key "<<" or value "=": text
                return event.value
        elif tag not in _SCALAR_TAGS:
            self.fail(f"the YAML tag {_tag(tag)} is not allowed (plain data only)")
        node = yaml.ScalarNode(tag, event.value)
        try:
            return self.loader.yaml_constructors[tag](self.loader, node)
        except (ValueError, yaml.YAMLError):
            self.fail(f"cannot read {show(event.value)} as {tag[len(_CORE) :]}")

    def add(self, value) -> None:
        """Place a finished value in the open container (or as the document)."""
        if not self.stack:
            self.document = value
            return
        top = self.stack[-1]
        if not top.is_map:
            if len(top.data) >= top.cap:
                self.fail(f"more than {top.cap} items in {show(top.label or 'the list')}")
            top.data.append(value)
        elif top.key is _NO_KEY:
            if isinstance(value, (list, dict)):
                self.fail("a mapping key must be a plain value, not a list or a mapping")
            if value in top.data:
                top.key = value
                self.fail("this key is given twice")
            if len(top.data) >= top.cap:
                self.fail(f"more than {top.cap} keys in {show(top.label or 'the mapping')}")
            top.key = value
        else:
            top.data[top.key] = value
            top.key = _NO_KEY

    def open(self, event, is_map: bool) -> None:
        tags = _MAP_TAGS if is_map else _SEQ_TAGS
        if event.tag not in tags:
            self.fail(f"the YAML tag {_tag(event.tag)} is not allowed (plain data only)")
        if len(self.stack) >= self.max_depth:
            self.fail(f"nested more than {self.max_depth} levels deep")
        self.count(1)
        label = ""
        if self.stack and self.stack[-1].is_map and self.stack[-1].key is not _NO_KEY:
            label = key_text(self.stack[-1].key)
        cap = self.item_caps.get(label, self.max_items)
        if event.anchor is not None:
            self.open_anchors.add(event.anchor)
        self.stack.append(_Frame({} if is_map else [], is_map, event.anchor, self.nodes - 1, cap, label))

    def close(self) -> None:
        frame = self.stack.pop()
        weight = self.nodes - frame.start
        if frame.anchor is not None:
            self.open_anchors.discard(frame.anchor)
            self.anchors[frame.anchor] = (frame.data, weight)
        self.add(frame.data)

    def run(self):
        """Return the document built from the loader's events (None for an empty stream)."""
        self.document = None
        documents = 0
        get, check = self.loader.get_event, self.loader.check_event
        while check():
            event = get()
            if event.start_mark is not None:
                self.line = event.start_mark.line + 1
            kind = type(event)
            if kind is yaml.ScalarEvent:
                self.count(1)
                value = self.scalar(event)
                if event.anchor is not None:
                    self.anchors[event.anchor] = (value, 1)
                self.add(value)
            elif kind is yaml.SequenceStartEvent:
                self.open(event, False)
            elif kind is yaml.MappingStartEvent:
                self.open(event, True)
            elif kind in (yaml.SequenceEndEvent, yaml.MappingEndEvent):
                self.close()
            elif kind is yaml.AliasEvent:
                if event.anchor in self.open_anchors:
                    self.fail(f"the alias *{event.anchor} refers to a node that contains it (recursive)")
                if event.anchor not in self.anchors:
                    self.fail(f"the alias *{event.anchor} has no anchor &{event.anchor} before it")
                value, weight = self.anchors[event.anchor]
                self.count(weight)
                self.add(value)
            elif kind is yaml.DocumentStartEvent:
                documents += 1
                if documents > 1:
                    self.fail("more than one YAML document: a scene file holds one")
        return self.document


def _read_text(path: str, max_bytes: int) -> str:
    """Return the UTF-8 text of ``path``, refused beyond ``max_bytes`` before it is read.

    Only a regular file is opened (:func:`planner._checks.file_problem`: a FIFO would block);
    a missing one is the ``open`` error's line.
    """
    if os.path.exists(path) and (why := file_problem(path, "scene")) is not None:
        raise ProblemFileError(why, path=path)
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > max_bytes:
                raise ProblemFileError(f"{path}: {size} bytes, more than the {max_bytes} read", path=path)
            blob = f.read(max_bytes + 1)
    except OSError as exc:
        raise ProblemFileError(f"{path}: cannot read: {exc.strerror}", path=path) from None
    if len(blob) > max_bytes:
        raise ProblemFileError(f"{path}: more than the {max_bytes} bytes read", path=path)
    try:
        return blob.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProblemFileError(f"{path}: not UTF-8 text (byte {exc.start})", path=path) from None


def _syntax_error(path: str, text: str, exc: yaml.YAMLError) -> ProblemFileError:
    """One line for PyYAML's multi-line syntax errors: the line, column and problem."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or getattr(exc, "reason", None) or str(exc)
    at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
    position = getattr(exc, "position", None)  # a ReaderError: a character offset
    if mark is None and isinstance(position, int):
        at = f" (line {text.count(chr(10), 0, position) + 1})"
    return ProblemFileError(f"{path}: not valid YAML{at}: {' '.join(str(problem).split())}", path=path)


def read_yaml(
    path,
    *,
    max_bytes: int = MAX_YAML_BYTES,
    max_nodes: int = MAX_YAML_NODES,
    max_depth: int = MAX_YAML_DEPTH,
    max_items: int = MAX_YAML_ITEMS,
    item_caps: Mapping[str, int] | None = None,
):
    """Return the one YAML document of the file ``path`` as plain data, within the caps.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    max_bytes, max_nodes, max_depth, max_items : int
        Caps on the file's size [bytes], its expanded node count, its nesting depth and the
        length of any one sequence or mapping (see the module docstring).
    item_caps : mapping of str to int, optional
        Length caps for the sequences and mappings held by the named keys, e.g.
        ``{"vertices": 1_000_000}`` (instead of ``max_items``).

    Returns
    -------
    dict, list, str, int, float, bool or None
        The document (None for an empty file). Values named by one anchor are shared.

    Raises
    ------
    ProblemFileError
        Unreadable, too large, not UTF-8, not YAML, or beyond a cap: one line with the file,
        the key path, the line and what was wrong.
    """
    path = as_path(path, "YAML file")
    text = _read_text(path, max_bytes)
    loader = _Loader(text)
    try:
        builder = _Builder(
            path, loader, max_nodes=max_nodes, max_depth=max_depth, max_items=max_items, item_caps=item_caps
        )
        return builder.run()
    except yaml.YAMLError as exc:
        raise _syntax_error(path, text, exc) from None
    finally:
        loader.dispose()
