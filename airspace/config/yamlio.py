"""YAML with positions: every value keeps the ``file:line:col`` it came from.

PyYAML's composer gives nodes with start marks; we build plain Python values from them and keep
a map from the dotted path (``fleets.0.count``) to its mark, so validation errors can point at the
exact place in the file. ``--set`` overrides are parsed as YAML scalars and marked ``--set``.
"""

from __future__ import annotations

import difflib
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


class _Loader(yaml.SafeLoader):
    pass


def load_yaml(path: Path) -> Located:
    """Parse ``path``; syntax errors become :class:`ConfigError` at the offending position."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"{path}:1:1: cannot read the file: {exc.strerror}") from None
    try:
        node = yaml.compose(text, Loader=_Loader)
    except yaml.MarkedYAMLError as exc:
        m = exc.problem_mark
        where = f"{path}:{m.line + 1}:{m.column + 1}" if m else f"{path}:1:1"
        raise ConfigError(f"{where}: YAML syntax: {exc.problem}") from None
    doc = Located(Path(path), None)
    if node is None:
        raise ConfigError(
            f"{path}:1:1: (top): the file is empty; a scenario needs at least a "
            "city: section (see worlds/city.yaml)"
        )
    doc.data = _build(node, (), doc.marks, path)
    if not isinstance(doc.data, dict):
        raise ConfigError(f"{path}:1:1: the file must be a mapping of sections (city:, run:, ...)")
    return doc


def _build(node: yaml.Node, loc: tuple, marks: dict, path: Path) -> Any:
    marks[loc] = (node.start_mark.line + 1, node.start_mark.column + 1)
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for knode, vnode in node.value:
            key = knode.value
            if key in out:
                m = knode.start_mark
                raise ConfigError(
                    f"{path}:{m.line + 1}:{m.column + 1}: {_dotted(loc + (key,))}: duplicate key"
                )
            out[key] = _build(vnode, (*loc, key), marks, path)
            marks[(*loc, key)] = (knode.start_mark.line + 1, knode.start_mark.column + 1)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_build(v, (*loc, i), marks, path) for i, v in enumerate(node.value)]
    loader = _Loader("")
    try:
        return loader.construct_object(node, deep=True)
    finally:
        loader.dispose()


def _dotted(loc: tuple) -> str:
    return ".".join(str(p) for p in loc) or "(top)"


def apply_override(doc: Located, item: str, label: str = "--set") -> None:
    """Apply ``a.b.0.c=value`` (value parsed as YAML) to ``doc`` in place.

    ``label`` names the command-line option the override came from, for error messages.
    """
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. run.seed=7")
    key, raw = item.split("=", 1)
    parts: list[Any] = [int(p) if p.isdigit() else p for p in key.strip().split(".")]
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    node = doc.data
    for i, p in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(node, list):
            if isinstance(p, int) and p == len(node):  # one past the end appends an item
                node.append([] if isinstance(nxt, int) else {})
            if not isinstance(p, int) or p >= len(node):
                raise ConfigError(f"--set: {_dotted(tuple(parts[: i + 1]))}: no such list item")
            node = node[p]
        else:
            if p not in node or node[p] is None:
                node[p] = [] if isinstance(nxt, int) else {}
            node = node[p]
    last = parts[-1]
    if isinstance(node, list):
        if not isinstance(last, int) or last > len(node):
            raise ConfigError(f"--set: {_dotted(tuple(parts))}: no such list item")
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
