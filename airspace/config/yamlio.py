"""YAML with positions: every value keeps the ``file:line:col`` it came from.

PyYAML's composer gives nodes with start marks; we build plain Python values from them and keep
a map from the dotted path (``fleets.0.count``) to its mark, so validation errors can point at the
exact place in the file. ``--set`` overrides are parsed as YAML scalars and marked ``--set``.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from airspace.errors import ConfigError


@dataclass
class Located:
    """A loaded document: plain data plus the position of every path in it."""

    path: Path
    data: Any
    marks: dict[tuple, tuple[int, int]] = field(default_factory=dict)  # path -> (line, col) 1-based
    overridden: set[tuple] = field(default_factory=set)
    labels: dict[tuple, str] = field(default_factory=dict)  # override -> CLI option that made it

    def where(self, loc: tuple) -> str:
        """``file:line:col`` of the longest known prefix of ``loc``."""
        loc = tuple(loc)
        for o in self.overridden:  # the override created or replaced this place
            if o[: len(loc)] == loc or loc[: len(o)] == o:
                if loc not in self.marks or loc[: len(o)] == o:
                    return self.labels.get(o, "--set")
        for k in range(len(loc), -1, -1):
            key = tuple(loc[:k])
            if key in self.marks:
                line, col = self.marks[key]
                return f"{self.path}:{line}:{col}"
        return f"{self.path}:1:1"


#: Limits on what a scenario file may ask of the loader (a real scenario is a few kB; the
#: limits stop alias bombs, runaway nesting and huge files before they cost time or memory).
MAX_BYTES = 8 * 2**20  # input file size
MAX_DEPTH = 64  # nesting of mappings and sequences
MAX_NODES = 200_000  # values after alias expansion
MAX_INT_DIGITS = 30  # an integer longer than this is no physical quantity

_STD = "tag:yaml.org,2002:"
#: the tags a scenario may use; others (python objects, !!binary, !!set, custom) are refused
ALLOWED_TAGS = {_STD + t for t in ("str", "int", "float", "bool", "null", "seq", "map")}


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """Safe loader without the timestamp resolver: a date-like scalar stays a string."""

    yaml_implicit_resolvers = {
        k: [(tag, rx) for tag, rx in v if tag != _STD + "timestamp"]
        for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }


# YAML 1.2 floats too: ``1e9`` and ``1.0e9`` (YAML 1.1 wants ``1.0e+9``) are numbers, not text
_Loader.add_implicit_resolver(
    _STD + "float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


class _LoaderPy(yaml.SafeLoader):
    yaml_implicit_resolvers = _Loader.yaml_implicit_resolvers


def _at(path: Any, mark: Any) -> str:
    if mark is None:
        return f"{path}:1:1"
    return f"{path}:{mark.line + 1}:{mark.column + 1}"


def _pos(raw: bytes, offset: int) -> str:
    """``line:col`` (1-based) of byte ``offset``."""
    line = raw.count(b"\n", 0, offset) + 1
    col = offset - (raw.rfind(b"\n", 0, offset) + 1) + 1
    return f"{line}:{col}"


def read_text(path: Path) -> str:
    """The file's text, UTF-8 only, size-limited; every problem is a located ``ConfigError``."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_BYTES + 1)
    except IsADirectoryError:
        raise ConfigError(f"{path}:1:1: is a folder, not a scenario file") from None
    except OSError as exc:
        raise ConfigError(f"{path}:1:1: cannot read the file: {exc.strerror}") from None
    if len(raw) > MAX_BYTES:
        raise ConfigError(f"{path}:1:1: the file is larger than {MAX_BYTES // 2**20} MiB; a "
                          "scenario is a few kB (put large data in a city file)")  # fmt: skip
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ConfigError(f"{path}:1:1: the file is UTF-16; save it as UTF-8")
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise ConfigError(f"{path}:{_pos(raw, nul)}: a NUL byte: this is not a text file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}:{_pos(raw, exc.start)}: byte 0x{raw[exc.start]:02x} is not "
                          "UTF-8; save the file as UTF-8") from None  # fmt: skip


def _syntax(path: Any, text: str, exc: yaml.YAMLError) -> ConfigError:
    if isinstance(exc, yaml.MarkedYAMLError):
        m = exc.problem_mark or exc.context_mark
        return ConfigError(f"{_at(path, m)}: YAML syntax: {exc.problem or exc.context}")
    if isinstance(exc, yaml.reader.ReaderError):
        line = text.count("\n", 0, exc.position) + 1
        col = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        return ConfigError(f"{path}:{line}:{col}: character {exc.character!r} is not allowed "
                           "in YAML")  # fmt: skip
    return ConfigError(f"{path}:1:1: YAML syntax: {exc}")


def _check_events(text: str, path: Any) -> None:
    """Walk the event stream (no recursion): nesting depth and tags, before composing."""
    depth = 0
    try:
        for ev in yaml.parse(text, Loader=_Loader):
            if isinstance(ev, yaml.CollectionStartEvent):
                depth += 1
                if depth > MAX_DEPTH:
                    raise ConfigError(f"{_at(path, ev.start_mark)}: nesting deeper than "
                                      f"{MAX_DEPTH} levels")  # fmt: skip
            elif isinstance(ev, yaml.CollectionEndEvent):
                depth -= 1
            tag = getattr(ev, "tag", None)
            if tag not in (None, "!") and tag not in ALLOWED_TAGS:
                raise ConfigError(f"{_at(path, ev.start_mark)}: tag {_short(tag)!r} is not "
                                  "allowed; a scenario holds plain values")  # fmt: skip
            if isinstance(ev, yaml.DocumentStartEvent) and ev.explicit and ev.version:
                pass
    except yaml.YAMLError as exc:
        raise _syntax(path, text, exc) from None


def _short(tag: str) -> str:
    return "!!" + tag[len(_STD) :] if tag.startswith(_STD) else tag


def load_yaml(path: Path) -> Located:
    """Parse ``path``; syntax errors become :class:`ConfigError` at the offending position."""
    text = read_text(Path(path))
    return load_text(text, path)


def load_text(text: str, path: Any) -> Located:
    """Parse YAML ``text`` (named ``path`` in errors) into a :class:`Located` mapping."""
    _check_events(text, path)
    try:
        node = yaml.compose(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise _syntax(path, text, exc) from None
    except RecursionError:  # pragma: no cover - the depth check runs first
        raise ConfigError(f"{path}:1:1: nesting too deep") from None
    doc = Located(Path(path), None)
    if node is None:
        raise ConfigError(
            f"{path}:1:1: (top): the file is empty; a scenario needs at least a "
            "city: section (see worlds/city.yaml)"
        )
    doc.data = _Builder(doc.marks, path).build(node, ())
    if not isinstance(doc.data, dict):
        raise ConfigError(f"{path}:1:1: the file must be a mapping of sections (city:, run:, ...)")
    return doc


def parse_value(raw: str, label: str) -> Any:
    """One ``--set`` value: a YAML scalar or flow collection, under the file's limits."""
    if not raw.strip():
        return ""
    try:
        _check_events(raw, label)
        node = yaml.compose(raw, Loader=_Loader)
    except (ConfigError, yaml.YAMLError):
        return raw  # not YAML: the text itself
    if node is None:
        return None
    try:
        return _Builder({}, label).build(node, ())
    except ConfigError as exc:
        msg = str(exc).split(": ", 1)[-1]
        raise ConfigError(f"{label}: {msg}") from None


_CTOR = yaml.constructor.SafeConstructor()
_SCALARS = {
    _STD + "int": yaml.constructor.SafeConstructor.construct_yaml_int,
    _STD + "float": yaml.constructor.SafeConstructor.construct_yaml_float,
    _STD + "bool": yaml.constructor.SafeConstructor.construct_yaml_bool,
    _STD + "null": yaml.constructor.SafeConstructor.construct_yaml_null,
}


class _Builder:
    """Plain values from composed nodes, with the position of each and an alias budget."""

    def __init__(self, marks: dict, path: Any) -> None:
        self.marks = marks
        self.path = path
        self.nodes = 0
        self.open: set[int] = set()  # nodes being built: an alias to one of them is a cycle

    def fail(self, node: yaml.Node, loc: tuple, msg: str) -> ConfigError:
        return ConfigError(f"{_at(self.path, node.start_mark)}: {_dotted(loc)}: {msg}")

    def build(self, node: yaml.Node, loc: tuple) -> Any:
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise self.fail(node, loc, f"more than {MAX_NODES:,} values (after expanding "
                            "aliases); is this an alias bomb?")  # fmt: skip
        if len(loc) > MAX_DEPTH:
            raise self.fail(node, loc, f"nesting deeper than {MAX_DEPTH} levels")
        self.marks[loc] = (node.start_mark.line + 1, node.start_mark.column + 1)
        if node.tag not in ALLOWED_TAGS:
            raise self.fail(node, loc, f"tag {_short(node.tag)!r} is not allowed; a scenario "
                            "holds plain values")  # fmt: skip
        if isinstance(node, yaml.ScalarNode):
            return self.scalar(node, loc)
        if id(node) in self.open:
            raise self.fail(node, loc, "an alias refers to the collection that contains it")
        self.open.add(id(node))
        try:
            if isinstance(node, yaml.MappingNode):
                return self.mapping(node, loc)
            return [self.build(v, (*loc, i)) for i, v in enumerate(node.value)]
        finally:
            self.open.discard(id(node))

    def mapping(self, node: yaml.MappingNode, loc: tuple) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for knode, vnode in node.value:
            if knode.tag == _STD + "merge":
                raise self.fail(knode, loc, "merge keys (<<) are not supported; write the "
                                "keys out")  # fmt: skip
            if not isinstance(knode, yaml.ScalarNode):
                raise self.fail(
                    knode,
                    loc,
                    "a key must be a plain name, not a "
                    f"{'list' if isinstance(knode, yaml.SequenceNode) else 'mapping'}",
                )
            key = self.scalar(knode, loc)
            if not isinstance(key, str | int) or isinstance(key, bool):
                key = knode.value  # yes/null/1.5 as a key: the text as written
            if key in out:
                raise self.fail(knode, (*loc, key), "duplicate key")
            out[key] = self.build(vnode, (*loc, key))
            self.marks[(*loc, key)] = (knode.start_mark.line + 1, knode.start_mark.column + 1)
        return out

    def scalar(self, node: yaml.ScalarNode, loc: tuple) -> Any:
        if node.tag == _STD + "int":
            digits = node.value.lstrip("+-").replace("_", "")
            if len(digits) > MAX_INT_DIGITS:
                raise self.fail(node, loc, f"an integer of {len(digits)} digits; no field takes "
                                "one that large")  # fmt: skip
        if node.tag == _STD + "str":
            return node.value
        try:
            return _SCALARS[node.tag](_CTOR, node)
        except (yaml.YAMLError, ValueError, TypeError, OverflowError) as exc:
            what = _short(node.tag)[2:]
            raise self.fail(
                node,
                loc,
                f"{node.value[:40]!r} is not a valid {what} ({str(exc).splitlines()[0][:80]})",
            ) from None


def _dotted(loc: tuple) -> str:
    # a key with control or line-separator characters is quoted, so a message stays one line
    return ".".join(str(p) if str(p).isprintable() else repr(str(p)) for p in loc) or "(top)"


def apply_override(doc: Located, item: str, label: str = "--set") -> None:
    """Apply ``a.b.0.c=value`` (value parsed as YAML) to ``doc`` in place.

    ``label`` names the command-line option the override came from, for error messages.
    """
    if "=" not in item:
        raise ConfigError(f"{label}: {item!r}: expected KEY=VALUE, e.g. run.seed=7")
    key, raw = item.split("=", 1)
    parts: list[Any] = [int(p) if p.isdigit() else p for p in key.strip().split(".")]
    if any(p == "" for p in parts):
        raise ConfigError(f"{label}: {item!r}: the key needs names between the dots, e.g. "
                          "run.seed=7")  # fmt: skip
    if len(parts) > MAX_DEPTH:
        raise ConfigError(f"{label}: {item!r}: the key is nested deeper than {MAX_DEPTH} levels")
    value = parse_value(raw, label)
    node = doc.data
    for i, p in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        here = _dotted(tuple(parts[: i + 1]))
        if isinstance(node, list):
            if isinstance(p, int) and p == len(node):  # one past the end appends an item
                node.append([] if isinstance(nxt, int) else {})
            if not isinstance(p, int) or p >= len(node):
                raise ConfigError(f"{label}: {here}: no such list item")
            node = node[p]
        elif isinstance(node, dict):
            if p not in node or node[p] is None:
                node[p] = [] if isinstance(nxt, int) else {}
            node = node[p]
        if not isinstance(node, dict | list):
            raise ConfigError(f"{label}: {here}: holds the value {node!r:.60}, not a mapping or "
                              f"list, so {_dotted(tuple(parts))} cannot be set")  # fmt: skip
    last = parts[-1]
    if isinstance(node, list):
        if not isinstance(last, int) or last > len(node):
            raise ConfigError(f"{label}: {_dotted(tuple(parts))}: no such list item")
        if last == len(node):
            node.append(value)
        else:
            node[last] = value
    else:
        node[last] = value
    doc.overridden.add(tuple(parts))
    doc.labels[tuple(parts)] = label


def validate(model: type[BaseModel], doc: Located, data: Any = None, prefix: tuple = ()) -> Any:
    """Validate ``data`` (default: the whole document) against ``model``; errors name the place."""
    root = doc.data if data is None else data
    try:
        return model.model_validate(root)
    except ValidationError as exc:
        raise ConfigError(explain(doc, exc, model, prefix, root)) from None


def explain(doc: Located, exc: ValidationError, model: type[BaseModel], prefix: tuple = (),
            root: Any = None) -> str:  # fmt: skip
    """One ``file:line:col: dotted.path: message`` line per pydantic error."""
    lines = []
    root = doc.data if root is None else root
    for err in exc.errors(include_url=False):
        member = any(isinstance(p, str) and p in _MEMBER_TAGS for p in err["loc"])
        loc = prefix + _strip_tags(err["loc"], root)
        msg = err["msg"]
        if member and loc and loc[-1] in UNION_HINTS:  # str-or-list fields: one clear message
            msg = UNION_HINTS[loc[-1]]
        if err["type"] == "extra_forbidden":
            hint = _did_you_mean(model, loc[len(prefix) :], root)
            msg = f"unknown key{hint}"
        elif err["type"] == "union_tag_invalid":
            tags = [
                t.strip(" '") for t in str(err.get("ctx", {}).get("expected_tags", "")).split(",")
            ]
            got = str(err.get("ctx", {}).get("tag", ""))
            close = difflib.get_close_matches(got, tags, n=1, cutoff=0.4)
            loc = (*loc, err.get("ctx", {}).get("discriminator", "kind").strip("'"))
            msg = f"unknown kind {got!r}" + (
                f"; did you mean {close[0]!r}?" if close else f"; use one of {', '.join(tags)}"
            )
        elif err["type"] == "missing":
            msg = "required field is missing; add it"
        lines.append(f"{doc.where(loc)}: {_dotted(loc)}: {msg}")
    return "\n".join(dict.fromkeys(lines))


def _strip_tags(raw: tuple, root: Any) -> tuple:
    """Drop pydantic's union labels from an error location, keeping real keys.

    A discriminated union inserts its tag (``procedural``) after the field; a plain union its
    member label (``str``). A tag is recognised at most once per place, where the document's
    ``kind`` there equals it, so a field that happens to share the tag's name survives.
    """
    out: list = []
    node = root
    tagged = False
    for p in raw:
        if isinstance(p, str) and not tagged:
            if p in _MEMBER_TAGS or p.startswith("function-"):
                tagged = True
                continue
            if p in _TAGS and isinstance(node, dict) and node.get("kind", p) == p:
                tagged = True
                continue
        tagged = False
        out.append(p)
        try:
            node = node[p]
        except (KeyError, IndexError, TypeError):
            node = None
    return tuple(out)


def _is_tag(p: Any) -> bool:
    # pydantic puts discriminated-union tags and function names into error locations
    return isinstance(p, str) and (p.startswith("function-") or p in _TAGS)


_TAGS: set[str] = set()
#: pydantic's labels of the members of a plain (non-discriminated) union, e.g. ``str``
_MEMBER_TAGS = {"str", "list[GuidanceShare]"}
#: a fix for fields that take one of several shapes
UNION_HINTS = {
    "guidance": "give one plugin name (e.g. none), or a list of {plugin, fraction, params} "
    "whose fractions add up to 1",
}


def register_union_tags(*tags: str) -> None:
    """Declare discriminator values that pydantic inserts into error locations."""
    _TAGS.update(tags)


def _did_you_mean(model: type[BaseModel], loc: tuple, root: Any) -> str:
    fields = _fields_at(model, loc[:-1], root)
    if not fields:
        return ""
    close = difflib.get_close_matches(str(loc[-1]), fields, n=1, cutoff=0.5)
    if close:
        return f"; did you mean {close[0]!r}?"
    return f"; allowed: {', '.join(sorted(fields))}"


def _fields_at(model: Any, loc: tuple, root: Any = None) -> list[str]:
    """Field names of the model reached by following ``loc`` through annotations.

    A union of models (``city:`` kinds, ``routes:`` kinds) is resolved by the ``kind`` the
    document gives at that place.
    """
    import typing

    cur: Any = model
    node = root
    for p in loc:
        cur = _pick(_unwrap(cur), node)
        try:
            node = node[p]
        except (KeyError, IndexError, TypeError):
            node = None
        if isinstance(p, int):
            args = typing.get_args(cur)
            if not args:
                return []
            cur = args[-1] if typing.get_origin(cur) is dict else args[0]
            continue
        if isinstance(cur, type) and issubclass(cur, BaseModel) and p in cur.model_fields:
            cur = cur.model_fields[p].annotation
        elif typing.get_origin(cur) is dict:
            cur = typing.get_args(cur)[1]
        else:
            return []
    cur = _pick(_unwrap(cur), node)
    if isinstance(cur, type) and issubclass(cur, BaseModel):
        return list(cur.model_fields)
    return []


def _pick(t: Any, node: Any) -> Any:
    """The member of a union of models whose ``kind`` default equals ``node['kind']``."""
    import types
    import typing

    if typing.get_origin(t) not in (typing.Union, types.UnionType) or not isinstance(node, dict):
        return t
    for a in typing.get_args(t):
        a = _unwrap(a)
        if isinstance(a, type) and issubclass(a, BaseModel) and "kind" in a.model_fields:
            if a.model_fields["kind"].default == node.get("kind", a.model_fields["kind"].default):
                return a
    return t


def _unwrap(t: Any) -> Any:
    import types
    import typing

    while True:
        origin = typing.get_origin(t)
        if origin is typing.Annotated:
            t = typing.get_args(t)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(t) if a is not type(None)]
            models = [a for a in args if isinstance(a, type) and issubclass(a, BaseModel)]
            t = models[0] if len(models) == 1 else (args[0] if len(args) == 1 else t)
            if t is not None and typing.get_origin(t) in (typing.Union, types.UnionType):
                return t
            if len(args) != 1 and len(models) != 1:
                return t
        else:
            return t
