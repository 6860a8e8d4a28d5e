"""The schema of the configuration: each key's type and range, read from conf/ itself.

Every key of conf/ states what it takes in a bracketed annotation that opens its comment::

    cell_m: 0.1               # [float > 0] map resolution
    tour: nearest             # [nearest | tsp] nearest: nearest-neighbour tour ...
    history_max_nodes: null   # [int >= 0 | null] at most this many history robots ...

This module reads those annotations (the grammar is below and in CONTRIBUTING.md, "Adding a
config key"), turns them into pydantic types, and checks a composed config against the
annotations of exactly the files that composed it (``conf/config.yaml`` and the chosen option
of each group, with the files their own defaults lists include). ``ncm_cli.config.compose``
calls :func:`check` on every config it returns, so a wrong type, a value out of range or an
unknown key is one line (``NcmError``) before any worker starts or any file is written.

Grammar of an annotation (``[`` ... ``]``, at the start of the key's own comment)::

    union   := alt ("|" alt)*
    alt     := "int" | "float" | "str" | "bool" | "null" | "any"
             | ("int" | "float") OP NUM                 e.g. float > 0, int >= 1
             | NUM LT ("int" | "float") LT NUM          e.g. 0 <= float <= 1, 0 < int <= 255
             | "list" "[" union ["," "len" [OP] INT] "]"  e.g. list[str], list[float > 0, len 2]
             | "dict" ["[" union "]"]                   any keys; values of that type (bare: anything)
             | "{" NAME ":" union ("," NAME ":" union)* "}"  a mapping with exactly these keys
             | WORD                                     a literal choice, e.g. nearest | tsp
    OP      := ">" | ">=" | "<" | "<="        LT := "<" | "<="

``float`` takes integers too (``cell_m=1``) but not booleans, words or inf / nan; ``int`` takes
integers only. A key whose value is a mapping written as a block (``mapping:`` and indented keys)
needs no annotation of its own: its keys carry theirs. A block annotated ``[dict...]`` is free
form: its keys carry none (``ablate.variants``, ``plots.colors``).

Extra keys (``+planner.KEY=...``) are accepted only where a group's option is open to them
(:data:`OPEN_OPTIONS`: users' planners under ``planner=custom`` bring their own keys).
"""

from __future__ import annotations

import difflib
import functools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

from ncm_cli.config_location import config_dir
from ncm_cli.errors import NcmError

# Group options whose config takes keys the schema does not list: a user's planner reads its own
# settings, given as `+planner.KEY=value` (conf/planner/custom.yaml, docs/planner-api.md).
OPEN_OPTIONS = {("planner", "custom")}

RESERVED = {"int", "float", "str", "bool", "null", "any", "list", "dict", "len"}


# ---------------------------------------------------------------------------------------------
# Annotation types


@dataclass(frozen=True)
class Scalar:
    kind: str  # int | float | str | bool
    lo: float | None = None
    lo_open: bool = False  # lo < x (else lo <= x)
    hi: float | None = None
    hi_open: bool = False

    def pytype(self):
        from typing import Annotated

        from pydantic import Field, Strict

        base = {"int": int, "float": float, "str": str, "bool": bool}[self.kind]
        limits = {}
        if self.lo is not None:
            limits["gt" if self.lo_open else "ge"] = self.lo
        if self.hi is not None:
            limits["lt" if self.hi_open else "le"] = self.hi
        if self.kind == "float":
            limits["allow_inf_nan"] = False
        return Annotated[base, Strict(), Field(**limits)] if limits else Annotated[base, Strict()]

    def _range(self) -> str:
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {_num(self.lo)}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {_num(self.hi)}")
        return (" " + " and ".join(parts)) if parts else ""

    def describe(self) -> str:
        noun = {"int": "an integer", "float": "a number", "str": "a string", "bool": "true or false"}[self.kind]
        return noun + self._range()

    def plural(self) -> str:
        noun = {"int": "integers", "float": "numbers", "str": "strings", "bool": "true / false values"}[self.kind]
        return noun + self._range()


@dataclass(frozen=True)
class Null:
    def pytype(self):
        return type(None)

    def describe(self) -> str:
        return "null"

    plural = describe


@dataclass(frozen=True)
class AnyT:
    def pytype(self):
        return Any

    def describe(self) -> str:
        return "anything"

    plural = describe


@dataclass(frozen=True)
class Choice:
    words: tuple[str, ...]

    def pytype(self):
        return Literal[self.words]

    def describe(self) -> str:
        return f"one of {', '.join(self.words)}" if len(self.words) > 1 else self.words[0]

    def plural(self) -> str:
        return f"values among {', '.join(self.words)}"


@dataclass(frozen=True)
class ListT:
    item: Any
    min_len: int | None = None
    max_len: int | None = None

    def pytype(self):
        from typing import Annotated

        from pydantic import Field

        limits = {k: v for k, v in (("min_length", self.min_len), ("max_length", self.max_len)) if v is not None}
        return Annotated[list[self.item.pytype()], Field(**limits)] if limits else list[self.item.pytype()]

    def describe(self) -> str:
        if self.min_len is not None and self.min_len == self.max_len:
            return f"a list of {self.min_len} {self.item.plural()}"
        size = []
        if self.min_len is not None:
            size.append("non-empty" if self.min_len == 1 else f"at least {self.min_len} long")
        if self.max_len is not None:
            size.append(f"at most {self.max_len} long")
        if size and size[0] == "non-empty":
            return f"a non-empty list of {self.item.plural()}" + (f", {size[1]}" if len(size) > 1 else "")
        return f"a list of {self.item.plural()}" + (f", {' and '.join(size)}" if size else "")

    def plural(self) -> str:
        return "lists of " + self.item.plural()


@dataclass(frozen=True)
class DictT:
    value: Any | None = None  # None: anything

    def pytype(self):
        return dict[str, self.value.pytype() if self.value is not None else Any]

    def describe(self) -> str:
        return "a mapping" + (f" of names to {self.value.plural()}" if self.value is not None else "")

    def plural(self) -> str:
        return "mappings" + (f" of names to {self.value.plural()}" if self.value is not None else "")


@dataclass(frozen=True)
class StructT:
    fields: tuple[tuple[str, Any], ...]

    def pytype(self):
        return _typed_dict("Struct", {k: t.pytype() for k, t in self.fields}, extra="forbid")

    def describe(self) -> str:
        return "a mapping {" + ", ".join(f"{k}: {t.describe()}" for k, t in self.fields) + "}"

    def plural(self) -> str:
        return "mappings {" + ", ".join(f"{k}: {t.describe()}" for k, t in self.fields) + "}"


@dataclass(frozen=True)
class UnionT:
    alts: tuple[Any, ...]

    def pytype(self):
        return Union[tuple(a.pytype() for a in self.alts)]  # noqa: UP007 (a runtime tuple of types)

    def describe(self) -> str:
        return " or ".join(a.describe() for a in self.alts)

    def plural(self) -> str:
        return " or ".join(a.plural() for a in self.alts)


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(float(x))


def _typed_dict(name: str, fields: dict, extra: str):
    from pydantic import ConfigDict
    from typing_extensions import TypedDict

    td = TypedDict(name, fields)
    td.__pydantic_config__ = ConfigDict(extra=extra)
    return td


# ---------------------------------------------------------------------------------------------
# The annotation parser

_TOKEN = re.compile(r"\s*(?:(<=|>=|<|>|\[|\]|\{|\}|,|\||:)|(-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)|([A-Za-z_][\w.\-]*))")


class AnnotationError(ValueError):
    """An annotation that does not follow the grammar (a bug in conf/, not bad user input)."""


def parse_annotation(text: str):
    """The type an annotation (without its outer brackets) stands for."""
    tokens, pos = [], 0
    text = text.strip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            raise AnnotationError(f"cannot read {text[pos:]!r} in [{text}]")
        tokens.append(m.group(1) or m.group(2) or m.group(3))
        pos = m.end()
        while pos < len(text) and text[pos].isspace():
            pos += 1
    parser = _Parser(tokens, text)
    node = parser.union()
    if parser.i != len(tokens):
        raise AnnotationError(f"unexpected {tokens[parser.i]!r} in [{text}]")
    return node


class _Parser:
    def __init__(self, tokens: list[str], text: str):
        self.t, self.i, self.text = tokens, 0, text

    def peek(self, k: int = 0) -> str | None:
        return self.t[self.i + k] if self.i + k < len(self.t) else None

    def take(self, expected: str | None = None) -> str:
        tok = self.peek()
        if tok is None or (expected is not None and tok != expected):
            raise AnnotationError(f"expected {expected or 'more'} in [{self.text}], got {tok!r}")
        self.i += 1
        return tok

    def number(self) -> float:
        tok = self.take()
        try:
            return float(tok)
        except ValueError:
            raise AnnotationError(f"expected a number in [{self.text}], got {tok!r}") from None

    def union(self):
        alts = [self.alt()]
        while self.peek() == "|":
            self.take("|")
            alts.append(self.alt())
        merged: list = []  # neighbouring literal words form one choice
        for alt in alts:
            if isinstance(alt, Choice) and merged and isinstance(merged[-1], Choice):
                merged[-1] = Choice(merged[-1].words + alt.words)
            else:
                merged.append(alt)
        return merged[0] if len(merged) == 1 else UnionT(tuple(merged))

    def alt(self):
        tok = self.peek()
        if tok is None:
            raise AnnotationError(f"an empty alternative in [{self.text}]")
        if re.fullmatch(r"-?\d.*", tok):  # 0 <= float <= 1
            lo = self.number()
            lo_open = self.take() == "<" if self.peek() in ("<", "<=") else self._bad("< or <=")
            kind = self.take()
            if kind not in ("int", "float"):
                raise AnnotationError(f"a range needs int or float in [{self.text}]")
            op = self.take()
            if op not in ("<", "<="):
                raise AnnotationError(f"expected < or <= in [{self.text}]")
            return Scalar(kind, lo, lo_open, self.number(), op == "<")
        if tok in ("int", "float"):
            self.take()
            if self.peek() in (">", ">=", "<", "<="):
                op, bound = self.take(), self.number()
                if op.startswith(">"):
                    return Scalar(tok, lo=bound, lo_open=op == ">")
                return Scalar(tok, hi=bound, hi_open=op == "<")
            return Scalar(tok)
        if tok in ("str", "bool"):
            self.take()
            return Scalar(tok)
        if tok == "null":
            self.take()
            return Null()
        if tok == "any":
            self.take()
            return AnyT()
        if tok == "list":
            self.take()
            self.take("[")
            item = self.union()
            min_len = max_len = None
            if self.peek() == ",":
                self.take(",")
                self.take("len")
                op = self.take() if self.peek() in (">", ">=", "<", "<=") else "="
                n = int(self.number())
                min_len, max_len = {"=": (n, n), ">=": (n, None), ">": (n + 1, None), "<=": (None, n), "<": (None, n - 1)}[op]
            self.take("]")
            return ListT(item, min_len, max_len)
        if tok == "dict":
            self.take()
            if self.peek() != "[":
                return DictT()
            self.take("[")
            value = self.union()
            self.take("]")
            return DictT(value)
        if tok == "{":
            self.take("{")
            fields = []
            while True:
                name = self.take()
                self.take(":")
                fields.append((name, self.union()))
                if self.peek() == "}":
                    break
                self.take(",")
            self.take("}")
            return StructT(tuple(fields))
        if re.fullmatch(r"[A-Za-z_][\w.\-]*", tok) and tok not in RESERVED:
            self.take()
            return Choice((tok,))
        raise AnnotationError(f"unexpected {tok!r} in [{self.text}]")

    def _bad(self, what: str):
        raise AnnotationError(f"expected {what} in [{self.text}], got {self.peek()!r}")


# ---------------------------------------------------------------------------------------------
# Reading conf/


@dataclass
class Leaf:
    """An annotated key: its type, the annotation as written, and where. A key without a usable
    annotation (``ok`` false; tests/test_config_schema.py refuses those) takes anything."""

    type: Any
    text: str
    where: str  # "planner/coscan.yaml:12"
    ok: bool = True


@dataclass
class Branch:
    """A block mapping whose keys carry their own annotations."""

    children: dict = field(default_factory=dict)
    where: str = ""


@dataclass
class ConfigFile:
    tree: Branch
    defaults: list  # the file's defaults list, as yaml.safe_load reads it
    missing: list[str]  # "file:line: key" of keys that lack an annotation
    errors: list[str]  # "file:line: key: what is wrong" (annotations that do not parse, misread lines)


_KEY = re.compile(r"^(?P<indent> *)(?P<key>[A-Za-z0-9_][\w\-.]*|\"[^\"]*\"|'[^']*')\s*:(?:\s+(?P<rest>.*)|\s*)$")


def split_comment(line: str) -> tuple[str, str | None]:
    """``line`` as (code, comment text after '#'), the '#' of a quoted string ("#1f77b4") kept."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'" and (i == 0 or line[i - 1] in " \t[{,:"):
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1] in " \t"):
            return line[:i].rstrip(), line[i + 1:].strip()
    return line.rstrip(), None


def annotation_of(comment: str | None) -> str | None:
    """The text inside the brackets that open ``comment`` (None: the comment has none)."""
    if not comment or not comment.startswith("["):
        return None
    depth = 0
    for i, ch in enumerate(comment):
        depth += ch in "[{"
        depth -= ch in "]}"
        if depth == 0:
            return comment[1:i]
    return None


def _free_form(kind) -> bool:
    alts = kind.alts if isinstance(kind, UnionT) else (kind,)
    return any(isinstance(a, (DictT, AnyT)) for a in alts)


def read_config_file(path: Path, name: str) -> ConfigFile:
    """The annotation tree of one yaml file of conf/ (``name``: its path under conf/, for messages).
    A line reader, since yaml parsers drop comments; yaml.safe_load's reading of the same file
    checks that the reader found exactly the keys yaml does."""
    import yaml

    lines = path.read_text(encoding="utf-8").splitlines()
    data = yaml.safe_load("\n".join(lines)) or {}
    root = Branch(where=name)
    stack: list[tuple[int, Branch | None]] = [(-1, root)]  # (indent, branch; None: free form, not read)
    missing, errors = [], []
    in_defaults = False
    for no, line in enumerate(lines, 1):
        code, comment = split_comment(line)
        if not code.strip():
            continue
        indent = len(code) - len(code.lstrip(" "))
        if in_defaults and (indent > 0 or code.lstrip().startswith("-")):
            continue
        in_defaults = False
        m = _KEY.match(code)
        if not m:
            errors.append(f"{name}:{no}: the schema reader cannot follow this line "
                          "(one key per line; lists and mappings on one line in flow style, or as blocks)")
            continue
        key, rest = m.group("key").strip("\"'"), (m.group("rest") or "").strip()
        if indent == 0 and key == "defaults" and not rest:
            in_defaults = True
            continue
        while stack[-1][0] >= indent:
            stack.pop()
        parent = stack[-1][1]
        if parent is None:  # inside a free-form mapping
            stack.append((indent, None))
            continue
        where = f"{name}:{no}"
        text = annotation_of(comment)
        leaf = None
        if text is not None:
            try:
                leaf = Leaf(parse_annotation(text), text, where)
            except AnnotationError as exc:
                errors.append(f"{where}: {key}: {exc}")
                leaf = Leaf(AnyT(), text, where, ok=False)
        if rest:  # a value on the line
            if text is None:
                missing.append(f"{where}: {key}")
                leaf = Leaf(AnyT(), "", where, ok=False)
            parent.children[key] = leaf
        elif leaf is not None:  # an annotated block: the annotation covers what is inside
            if leaf.ok and not _free_form(leaf.type):
                errors.append(f"{where}: {key}: a block mapping is annotated [dict...] (free form) or not at all")
            parent.children[key] = leaf
            stack.append((indent, None))
        else:
            branch = Branch(where=where)
            parent.children[key] = branch
            stack.append((indent, branch))
    _same_keys(root, {k: v for k, v in data.items() if k != "defaults"}, name, errors)
    return ConfigFile(root, list(data.get("defaults") or []), missing, errors)


def _same_keys(branch: Branch, data: dict, name: str, errors: list, prefix: str = "") -> None:
    for key, value in data.items():
        node = branch.children.get(str(key))
        if node is None:
            errors.append(f"{name}: {prefix}{key}: the schema reader did not find this key")
        elif isinstance(node, Branch):
            if isinstance(value, dict):
                _same_keys(node, value, name, errors, f"{prefix}{key}.")
            else:
                errors.append(f"{node.where}: {prefix}{key}: read as a block mapping, but yaml reads {value!r}")
    for key in set(branch.children) - {str(k) for k in data}:
        errors.append(f"{branch.children[key].where}: {prefix}{key}: not a key of the file as yaml reads it")


def conf_files(conf: Path | None = None) -> dict[str, ConfigFile]:
    """Every yaml file of conf/, by its path under conf/ (``planner/coscan.yaml``)."""
    conf = conf or _config_dir()
    return {p.relative_to(conf).as_posix(): _read_cached(p, p.relative_to(conf).as_posix(), p.stat().st_mtime_ns)
            for p in sorted(conf.rglob("*.yaml"))}


@functools.lru_cache(maxsize=128)
def _read_cached(path: Path, name: str, mtime_ns: int) -> ConfigFile:
    return read_config_file(path, name)


def _config_dir() -> Path:
    return config_dir()


# ---------------------------------------------------------------------------------------------
# The schema of a composition


def _merge(into: Branch, other: Branch) -> Branch:
    out = Branch(dict(into.children), into.where)
    for key, node in other.children.items():
        old = out.children.get(key)
        out.children[key] = _merge(old, node) if isinstance(old, Branch) and isinstance(node, Branch) else node
    return out


def _option_tree(group: str, option: str, files: dict[str, ConfigFile], seen: tuple = ()) -> Branch:
    """The annotations of ``group/option.yaml`` merged with those of the files its defaults list names."""
    name = f"{group}/{option}.yaml"
    if name not in files:
        raise NcmError(f"unknown {group} '{option}'")
    if name in seen:
        raise AnnotationError(f"conf/{name}: its defaults list includes itself")
    own = files[name]
    tree, self_done = Branch(where=name), False
    for item in own.defaults or ["_self_"]:
        if item == "_self_":
            tree, self_done = _merge(tree, own.tree), True
        elif isinstance(item, str) and "/" not in item and ":" not in item:
            tree = _merge(tree, _option_tree(group, item, files, seen + (name,)))
        else:
            raise AnnotationError(f"conf/{name}: the schema reads defaults of the same group only, got {item!r}")
    return tree if self_done else _merge(tree, own.tree)


@dataclass
class Schema:
    tree: Branch  # the merged annotation tree of the composition
    open_paths: frozenset  # dotted paths whose mapping takes extra keys
    adapter: Any  # pydantic TypeAdapter of the whole config


@functools.lru_cache(maxsize=64)
def _schema(choices: tuple[tuple[str, str], ...], config_name: str, stamp: tuple) -> Schema:
    files = conf_files()
    root_name = f"{config_name}.yaml"
    if root_name not in files:
        raise NcmError(f"no conf/{root_name}")
    # Hydra's choices (not the root's defaults list) say which option of each group was composed,
    # groups added with +group=option included.
    tree = files[root_name].tree
    groups = dict(choices)
    for group, option in groups.items():
        if option is not None:
            tree = _merge(tree, Branch({group: _option_tree(group, option, files)}))
    open_paths = frozenset(g for g, o in groups.items() if takes_own_keys(g, o))
    from pydantic import TypeAdapter

    return Schema(tree, open_paths, TypeAdapter(_branch_type(tree, "", open_paths)))


def takes_own_keys(group: str, option: str) -> bool:
    """Whether ``group=option`` takes keys its files do not list (``+planner.my_weight=0.5``)."""
    return (group, option) in OPEN_OPTIONS


def _branch_type(branch: Branch, path: str, open_paths: frozenset):
    fields = {}
    for key, node in branch.children.items():
        sub = f"{path}.{key}" if path else key
        fields[key] = _branch_type(node, sub, open_paths) if isinstance(node, Branch) else node.type.pytype()
    name = "Config_" + re.sub(r"\W", "_", path or "root")
    return _typed_dict(name, fields, extra="allow" if path in open_paths else "forbid")


def _stamp() -> tuple:
    """Changes when a file of conf/ changes (the cache of schemas follows the files)."""
    conf = _config_dir()
    return tuple((p.name, p.stat().st_mtime_ns) for p in sorted(conf.rglob("*.yaml")))


def schema_for(choices: dict[str, str | None], config_name: str = "config") -> Schema:
    """The schema of a config composed with these group choices (Hydra's ``runtime.choices``)."""
    groups = {p.name for p in _config_dir().iterdir() if p.is_dir()}
    picked = tuple(sorted((g, o) for g, o in choices.items() if g in groups))
    return _schema(picked, config_name, _stamp())


# ---------------------------------------------------------------------------------------------
# Checking a config


def check(cfg, choices: dict[str, str | None], config_name: str = "config") -> None:
    """NcmError (one line: the key, the value and what is allowed) for the first key of ``cfg``
    that its annotation refuses, or that no file of the composition has."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    schema = schema_for(choices, config_name)
    try:
        data = OmegaConf.to_container(cfg, resolve=True) if not isinstance(cfg, dict) else cfg
    except OmegaConfBaseException as exc:
        from ncm_cli.errors import first_line

        raise NcmError(f"bad config: {first_line(exc)}") from None
    check_data(data, schema)


def check_data(data: dict, schema: Schema) -> None:
    from pydantic import ValidationError

    try:
        schema.adapter.validate_python(data)
    except ValidationError as exc:
        raise NcmError(_message(exc.errors()[0], data, schema)) from None


def _message(error: dict, data: dict, schema: Schema) -> str:
    loc = [str(p) for p in error["loc"]]
    if error["type"] == "extra_forbidden":
        key = ".".join(loc)
        message = unknown_key_message(key, leaf_paths(schema.tree))
        own = [f"{g}={o}" for g, o in sorted(OPEN_OPTIONS) if g == loc[0] and g not in schema.open_paths]
        return message + (f"; a key of your own planner needs {own[0]}" if own and len(loc) == 2 else "")
    path, node, value = _locate(loc, schema.tree, data)
    if error["type"] == "missing" and node is not None and value is _ABSENT:
        return f"config key {path} is missing: it takes {_describe(node)}"
    return f"{path}={format_value(value)} is not valid: expected {_describe(node)}"


_ABSENT = object()


def _describe(node) -> str:
    if isinstance(node, Branch):
        return "a mapping of " + ", ".join(node.children)
    return node.describe()


def _locate(loc: list[str], tree: Branch, data: Any) -> tuple[str, Any, Any]:
    """The deepest key of ``loc`` the schema describes: (dotted path, its type, its value)."""
    node: Any = tree
    path: list[str] = []
    value = data
    for part in loc:
        nxt = None
        if isinstance(node, Branch) and part in node.children:
            child = node.children[part]
            nxt = child.type if isinstance(child, Leaf) else child
        else:
            inner = node
            if isinstance(inner, UnionT):  # a mapping or null: look inside the mapping
                maps = [a for a in inner.alts if isinstance(a, (DictT, StructT))]
                inner = maps[0] if len(maps) == 1 else None
            if isinstance(inner, DictT) and inner.value is not None and isinstance(value, dict) and part in value:
                nxt = inner.value
            elif isinstance(inner, StructT) and part in dict(inner.fields):
                nxt = dict(inner.fields)[part]
        if nxt is None:
            break
        node = nxt
        path.append(part)
        value = value.get(part, _ABSENT) if isinstance(value, dict) else _ABSENT
    return ".".join(path), node, value


def format_value(value: Any) -> str:
    """A value as it is written on the command line: 0, 'abc', null, true, [1, 2]."""
    if value is _ABSENT:
        return "(absent)"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        text = repr(value)
    elif isinstance(value, list):
        text = "[" + ", ".join(format_value(v) for v in value) + "]"
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{k}: {format_value(v)}" for k, v in value.items()) + "}"
    else:
        text = repr(value)
    text = text.replace("\n", " ")
    return text if len(text) <= 80 else text[:77] + "..."


def leaf_paths(tree: Branch, prefix: str = "") -> list[str]:
    """Every annotated key of ``tree``, dotted."""
    out = []
    for key, node in tree.children.items():
        path = f"{prefix}{key}"
        out.extend(leaf_paths(node, path + ".") if isinstance(node, Branch) else [path])
    return out


def unknown_key_message(key: str, valid: list[str], hint: str = "") -> str:
    """``unknown config key 'mapping.cel_m'; nearest valid keys: mapping.cell_m (see ...)``:
    the nearest keys beside it (difflib), else the nearest anywhere."""
    parent, _, last = key.rpartition(".")
    siblings = [v.rpartition(".")[2] for v in valid if v.rpartition(".")[0] == parent]
    near = [f"{parent}.{m}" if parent else m for m in difflib.get_close_matches(last, siblings, n=3, cutoff=0.6)]
    near = near or difflib.get_close_matches(key, valid, n=3, cutoff=0.75)
    near_text = f"; nearest valid keys: {', '.join(near)}" if near else hint
    return f"unknown config key '{key}'{near_text} (see `ncm <command> --cfg` for valid keys)"


def leaf_paths_of(cfg) -> list[str]:
    """Every key of a composed config, dotted: mappings and the keys inside them."""
    from omegaconf import OmegaConf

    def walk(node, prefix: str):
        for key, value in node.items():
            path = f"{prefix}{key}"
            yield path
            if isinstance(value, dict):
                yield from walk(value, path + ".")

    data = OmegaConf.to_container(cfg, resolve=False) if not isinstance(cfg, dict) else cfg
    return list(walk(data, ""))


def all_paths() -> list[str]:
    """Every key any composition can have (all options of every group), dotted."""
    files = conf_files()
    out = leaf_paths(files["config.yaml"].tree)
    groups = sorted({name.split("/", 1)[0] for name in files if "/" in name})
    for group in groups:
        for name in sorted(files):
            if name.startswith(group + "/") and not name.rsplit("/", 1)[1].startswith("_"):
                option = name.rsplit("/", 1)[1][: -len(".yaml")]
                out.extend(leaf_paths(_option_tree(group, option, files), group + "."))
    return sorted(set(out))


def key_type(path: str):
    """The annotated type of one dotted key as the files of conf/ have it (None: no such key).
    A key of a group has one annotation in every option of the group (tests/test_config_schema.py)."""
    for tree in _all_trees():
        node: Any = tree
        for part in path.split("."):
            node = node.children.get(part) if isinstance(node, Branch) else None
            if node is None:
                break
        if isinstance(node, Leaf):
            return node.type
    return None


def _all_trees() -> list[Branch]:
    files = conf_files()
    trees = [files["config.yaml"].tree]
    for name in sorted(files):
        if "/" in name and not name.rsplit("/", 1)[1].startswith("_"):
            group, option = name[: -len(".yaml")].split("/", 1)
            trees.append(Branch({group: _option_tree(group, option, files)}))
    return trees


def check_values(data: dict, keys: list[str]) -> None:
    """Check only ``keys`` of ``data`` (a stored run's config with overrides on it: a key the run's
    conf/ had not yet is fine, so the config as a whole is not checked)."""
    from pydantic import TypeAdapter, ValidationError

    for key in keys:
        kind = key_type(key)
        if kind is None:
            continue
        value: Any = data
        for part in key.split("."):
            value = value.get(part, _ABSENT) if isinstance(value, dict) else _ABSENT
        if value is _ABSENT:
            continue
        try:
            TypeAdapter(kind.pytype()).validate_python(value)
        except ValidationError:
            raise NcmError(f"{key}={format_value(value)} is not valid: expected {kind.describe()}") from None
