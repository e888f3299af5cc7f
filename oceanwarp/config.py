"""Loading configs: safe YAML with source positions, `extends`, `--set`, validation.

Every problem is reported as a `ConfigIssue`, a single line of the form
``FILE:LINE:COL: key.path: message``; `load` collects all of them and raises one
`ConfigError` so that `oceanwarp validate` can show every problem at once.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
import typing
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from oceanwarp.schema import Config

# Hostile input limits: a document may not expand to more values than this through
# aliases, nor nest deeper, nor be larger.
MAX_NODES = 100_000
MAX_DEPTH = 64
MAX_BYTES = 4 * 1024 * 1024

Path_ = tuple[str | int, ...]


@dataclass(frozen=True)
class Location:
    file: str
    line: int  # 1-based
    col: int  # 1-based

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


@dataclass(frozen=True)
class ConfigIssue:
    location: Location
    key: str
    message: str

    def __str__(self) -> str:
        key = self.key or "(document)"
        message = " ".join(self.message.split())  # always one line
        return f"{self.location}: {key}: {message}"


class ConfigError(Exception):
    """One or more problems in a config; str() gives one line per problem."""

    def __init__(self, issues: list[ConfigIssue]):
        self.issues = issues
        super().__init__("\n".join(str(i) for i in issues))


def format_path(path: Path_) -> str:
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + p
    return out


# --------------------------------------------------------------------------- YAML


@dataclass
class Document:
    """Plain data (dicts, lists, scalars) plus the source position of every value and key."""

    data: Any
    values: dict[Path_, Location] = field(default_factory=dict)
    keys: dict[Path_, Location] = field(default_factory=dict)


_STANDARD_TAGS = {
    "tag:yaml.org,2002:" + t
    for t in ("str", "int", "float", "bool", "null", "map", "seq", "timestamp")
}


class _Composer:
    """Turns a composed YAML node tree into plain data, checking tags and limits."""

    def __init__(self, file: str, issues: list[ConfigIssue]):
        self.file = file
        self.issues = issues
        self.count = 0
        self.constructor = yaml.constructor.SafeConstructor()
        self.doc = Document(None)

    def loc(self, mark) -> Location:
        return Location(self.file, mark.line + 1, mark.column + 1)

    def fail(self, mark, path: Path_, message: str):
        self.issues.append(ConfigIssue(self.loc(mark), format_path(path), message))

    def convert(self, node, path: Path_ = ()) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            raise _Abort(self.loc(node.start_mark), path,
                         f"document expands to more than {MAX_NODES} values "
                         "(recursive or exponential YAML aliases are not allowed)")
        if len(path) > MAX_DEPTH:
            raise _Abort(self.loc(node.start_mark), path,
                         f"document nests deeper than {MAX_DEPTH} levels")
        self.doc.values[path] = self.loc(node.start_mark)
        if node.tag not in _STANDARD_TAGS:
            raise _Abort(self.loc(node.start_mark), path,
                         f"YAML tag {node.tag.replace('tag:yaml.org,2002:', '!!')} is not "
                         "allowed (configs hold plain values only)")
        if isinstance(node, yaml.MappingNode):
            out: dict[str, Any] = {}
            for knode, vnode in node.value:
                if isinstance(knode, yaml.ScalarNode) and knode.value == "<<":
                    raise _Abort(self.loc(knode.start_mark), path,
                                 "YAML merge keys (<<) are not supported; use extends")
                if not isinstance(knode, yaml.ScalarNode) or knode.tag not in _STANDARD_TAGS:
                    raise _Abort(self.loc(knode.start_mark), path, "keys must be plain strings")
                key = str(self.constructor.construct_object(knode))
                sub = (*path, key)
                if key in out:
                    self.fail(knode.start_mark, sub, "duplicate key")
                self.doc.keys[sub] = self.loc(knode.start_mark)
                out[key] = self.convert(vnode, sub)
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.convert(v, (*path, i)) for i, v in enumerate(node.value)]
        return self.constructor.construct_object(node)


class _Abort(Exception):
    def __init__(self, location: Location, path: Path_, message: str):
        self.issue = ConfigIssue(location, format_path(path), message)


def parse_yaml(text: str | bytes, file: str, issues: list[ConfigIssue]) -> Document | None:
    """Parse one YAML document safely; problems are appended to `issues`."""
    origin = Location(file, 1, 1)
    if isinstance(text, bytes):
        if len(text) > MAX_BYTES:
            issues.append(ConfigIssue(origin, "", f"file is larger than {MAX_BYTES} bytes"))
            return None
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as e:
            line = text[: e.start].count(b"\n") + 1
            col = e.start - (text.rfind(b"\n", 0, e.start) + 1) + 1
            issues.append(ConfigIssue(Location(file, line, col), "",
                                      f"not valid UTF-8 (byte 0x{text[e.start]:02x})"))
            return None
    comp = _Composer(file, issues)
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        loc = comp.loc(mark) if mark else origin
        msg = (e.problem or e.context or "invalid YAML").strip()
        issues.append(ConfigIssue(loc, "", f"YAML syntax error: {msg}"))
        return None
    except yaml.reader.ReaderError as e:
        line = text.count("\n", 0, e.position) + 1
        col = e.position - (text.rfind("\n", 0, e.position) + 1) + 1
        ch = e.character if isinstance(e.character, int) else ord(e.character)
        issues.append(ConfigIssue(Location(file, line, col), "",
                                  f"control character 0x{ch:02x} is not allowed in YAML"))
        return None
    except yaml.YAMLError as e:
        issues.append(ConfigIssue(origin, "", f"YAML error: {e}"))
        return None
    except RecursionError:
        issues.append(ConfigIssue(origin, "", "document nests too deeply"))
        return None
    if node is None:
        issues.append(ConfigIssue(origin, "", "file is empty; expected a mapping of config keys"))
        return None
    try:
        comp.doc.data = comp.convert(node)
    except _Abort as a:
        issues.append(a.issue)
        return None
    except RecursionError:
        issues.append(ConfigIssue(origin, "", "document nests too deeply"))
        return None
    if not isinstance(comp.doc.data, dict):
        issues.append(ConfigIssue(comp.loc(node.start_mark), "",
                                  "expected a mapping of config keys at the top level"))
        return None
    return comp.doc


# --------------------------------------------------------------------------- merging


def _merge(base: Document, over: Document) -> Document:
    """Deep-merge `over` onto `base`: mappings merge key by key, everything else replaces."""
    values = dict(base.values)
    keys = dict(base.keys)

    def take(prefix: Path_):
        """Positions under `prefix` now come from `over`."""
        n = len(prefix)
        for mine, theirs in ((values, over.values), (keys, over.keys)):
            for p in [p for p in mine if p[:n] == prefix]:
                del mine[p]
            mine.update({p: loc for p, loc in theirs.items() if p[:n] == prefix})

    def rec(b, o, path: Path_):
        if not (isinstance(b, dict) and isinstance(o, dict)):
            take(path)
            return o
        out = dict(b)
        for k, v in o.items():
            sub = (*path, k)
            if k in b:
                out[k] = rec(b[k], v, sub)
            else:
                out[k] = v
                take(sub)
        if path not in values and path in over.values:
            values[path] = over.values[path]
        return out

    return Document(rec(base.data, over.data, ()), values, keys)


def _load_file(path: Path, issues: list[ConfigIssue], stack: tuple[Path, ...],
               shown: str, at: ConfigIssue | None = None) -> Document | None:
    def problem(msg: str):
        if at is not None:
            issues.append(ConfigIssue(at.location, at.key, msg))
        else:
            issues.append(ConfigIssue(Location(shown, 1, 1), "", msg))

    try:
        real = path.resolve()
    except OSError as e:
        problem(f"cannot read {shown}: {e.strerror}")
        return None
    if real in stack:
        chain = " -> ".join(p.name for p in (*stack, real))
        problem(f"extends cycle: {chain}")
        return None
    if path.is_dir():
        problem(f"{shown} is a directory, not a config file")
        return None
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        problem(f"file not found: {shown}")
        return None
    except OSError as e:
        problem(f"cannot read {shown}: {e.strerror}")
        return None
    doc = parse_yaml(raw, shown, issues)
    if doc is None:
        return None
    parent = doc.data.pop("extends", None)
    if parent is None:
        return doc
    ext_loc = doc.values.get(("extends",), Location(shown, 1, 1))
    doc.values.pop(("extends",), None)
    doc.keys.pop(("extends",), None)
    parents = parent if isinstance(parent, list) else [parent]
    base: Document | None = Document({})
    for i, p in enumerate(parents):
        if not isinstance(p, str) or not p:
            issues.append(ConfigIssue(ext_loc, "extends",
                                      "must be a file name or a list of file names"))
            return None
        target = (path.parent / p)
        shown_target = str(Path(shown).parent / p) if Path(shown).parent != Path(".") else p
        here = ConfigIssue(ext_loc, "extends" if len(parents) == 1 else f"extends[{i}]", "")
        pdoc = _load_file(target, issues, (*stack, real), shown_target, here)
        if pdoc is None:
            return None
        base = _merge(base, pdoc)
    return _merge(base, doc)


# --------------------------------------------------------------------------- overrides


OVERRIDE_PREFIX = "<--set "
"""How the location of a value given with ``--set`` names its source (`parse_override`)."""


def parse_override(text: str, index: int, issues: list[ConfigIssue]) -> Document | None:
    """`key.path=value` -> a Document holding only that key, value parsed as YAML."""
    src = f"{OVERRIDE_PREFIX}{text}>"
    key, eq, value = text.partition("=")
    key = key.strip()
    if not eq or not key:
        issues.append(ConfigIssue(Location(src, 1, 1), key, "expected --set key.path=value"))
        return None
    parts = key.split(".")
    if any(not p for p in parts):
        issues.append(ConfigIssue(Location(src, 1, 1), key, "empty segment in key path"))
        return None
    if parts[0] == "extends":
        issues.append(ConfigIssue(Location(src, 1, 1), key, "extends cannot be set here"))
        return None
    vissues: list[ConfigIssue] = []
    vdoc = parse_yaml(f"v: {value}" if value.strip() else "v: null", src, vissues)
    col = len(key) + 2
    for i in vissues:
        issues.append(ConfigIssue(Location(src, 1, col), key, i.message))
    if vdoc is None:
        return None
    loc = Location(src, 1, col)
    path: Path_ = tuple(parts)
    data: Any = vdoc.data["v"]
    doc = Document({}, {(): loc}, {})
    cur = doc.data
    for i, p in enumerate(parts[:-1]):
        cur[p] = {}
        cur = cur[p]
        doc.values[tuple(parts[: i + 1])] = loc
    cur[parts[-1]] = data
    for p in vdoc.values:
        doc.values[path + p[1:]] = loc
    for i in range(1, len(parts) + 1):
        doc.keys[tuple(parts[:i])] = Location(src, 1, 1)
    return doc


# --------------------------------------------------------------------------- validation


def _unwrap_model(annotation) -> type[BaseModel] | None:
    """The BaseModel class inside an annotation such as `Foo`, `list[Foo]`, `Foo | None`."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        m = _unwrap_model(arg)
        if m is not None:
            return m
    return None


def _model_at(path: Path_) -> type[BaseModel] | None:
    model: type[BaseModel] | None = Config
    for p in path:
        if isinstance(p, int) or model is None:
            continue
        f = model.model_fields.get(p)
        model = _unwrap_model(f.annotation) if f else None
    return model


def _suggest(path: Path_, name: str) -> str:
    model = _model_at(path[:-1])
    if model is None:
        return ""
    names = list(model.model_fields)
    if path[:-1] == ():
        names.append("extends")
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    if not close:
        return f" (known keys: {', '.join(names)})"
    return f"; did you mean {format_path((*path[:-1], close[0]))}?"


def _describe(err: dict, data_path: Path_) -> str:
    kind = err["type"]
    ctx = err.get("ctx") or {}
    value = err.get("input")
    shown = _show(value)
    if kind == "extra_forbidden":
        return "unknown key" + _suggest(data_path, str(data_path[-1]))
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<",
              "less_than_equal": "<="}[kind]
        limit = next(iter(ctx.values()))
        return f"must be {op} {limit}, got {shown}"
    if kind == "finite_number":
        return f"must be a finite number, got {shown}"
    if kind == "value_error":
        return str(ctx.get("error", err["msg"]))
    if kind in ("enum", "literal_error"):
        expected = ctx.get("expected", "")
        msg = f"must be one of {expected}, got {shown}"
        if isinstance(value, str):
            options = [o.strip(" '") for o in expected.replace(" or ", ", ").split(",")]
            close = difflib.get_close_matches(value, options, n=1, cutoff=0.6)
            if close:
                msg += f"; did you mean {close[0]}?"
        return msg
    if kind in ("missing", "too_long", "too_short") and isinstance(value, list | tuple):
        n = _tuple_length(data_path)
        if n:
            return f"must be a list of {n} values, got {len(value)}"
    if kind == "model_type":
        return f"must be a mapping of keys, got {shown}"
    if kind in _STRICT_TYPES:
        return f"must be {_STRICT_TYPES[kind]}, got {shown}{_type_hint(kind, value)}"
    msg = err["msg"]
    msg = msg.replace("Input should be", "must be")
    if not msg.startswith("must"):
        msg = msg[0].lower() + msg[1:]
    return f"{msg}, got {shown}"


_STRICT_TYPES = {"int_type": "an integer", "float_type": "a number",
                 "bool_type": "true or false", "string_type": "a string"}
"""Strict scalar types (schema.py): pydantic's error kind -> what the value must be."""


def _type_hint(kind: str, value) -> str:
    """How to write `value` so that it has the type `kind` wants, if it is close."""
    if isinstance(value, str) and kind != "string_type":
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            return ""
        wants = {"int_type": int, "float_type": int | float, "bool_type": bool}[kind]
        same = isinstance(parsed, wants) and (kind == "bool_type") == isinstance(parsed, bool)
        return " (a string: write it without quotes)" if same else ""
    if kind == "int_type" and isinstance(value, float) and value.is_integer():
        return f" (write {int(value)})"
    if kind == "string_type" and isinstance(value, int | float | bool):
        return " (quote it to make it a string)"
    return ""


def _tuple_length(path: Path_) -> int | None:
    """Length of the fixed-size tuple field at `path` (e.g. 3 for a position)."""
    model = _model_at(path[:-1])
    f = model.model_fields.get(path[-1]) if model and path and isinstance(path[-1], str) else None
    if f is None:
        return None
    for ann in (f.annotation, *typing.get_args(f.annotation)):
        if typing.get_origin(ann) is tuple:
            args = typing.get_args(ann)
            if args and args[-1] is not Ellipsis:
                return len(args)
    return None


def _show(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"  # as YAML writes them
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _data_path(data: Any, loc: tuple) -> Path_:
    """Map a pydantic error location onto the data, skipping union branch names."""
    out: list[str | int] = []
    cur = data
    for seg in loc:
        if isinstance(cur, dict) and isinstance(seg, str) and seg in cur:
            cur = cur[seg]
            out.append(seg)
        elif isinstance(cur, list | tuple) and isinstance(seg, int) and 0 <= seg < len(cur):
            cur = cur[seg]
            out.append(seg)
    return tuple(out)


def _locate(doc: Document, path: Path_, key: bool) -> Location:
    table = doc.keys if key else doc.values
    p = path
    while p:
        if p in table:
            return table[p]
        if p in doc.values:
            return doc.values[p]
        p = p[:-1]
    return doc.values.get((), Location("<config>", 1, 1))


def _named_field(doc: Document, path: Path_, message: str) -> Location | None:
    """Where an error about a whole mapping (a model-level check such as "look_at must
    differ from position") is best pointed: at a field of it that the message names, one
    given with ``--set`` before one from a file (the override is what the user just
    changed), else the one named first; None when the message names none of its keys."""
    node = doc.data
    for seg in path:
        node = node.get(seg) if isinstance(node, dict) else None
    if not isinstance(node, dict):
        return None
    named = []
    for key in node:
        m = re.search(rf"\b{re.escape(key)}\b", message)
        where = doc.values.get((*path, key))
        if m and where is not None:
            named.append((not where.file.startswith(OVERRIDE_PREFIX), m.start(), where))
    return min(named, key=lambda n: n[:2])[2] if named else None


def validate_document(doc: Document) -> tuple[Config | None, list[ConfigIssue]]:
    try:
        return Config.model_validate(doc.data), []
    except ValidationError as e:
        errors = e.errors()
    issues: list[ConfigIssue] = []
    seen: dict[Path_, int] = {}
    for err in errors:
        path = _data_path(doc.data, err["loc"])
        if err["type"] == "none_required" and any(
            p[: len(path)] == path for p in seen
        ):
            continue
        if path in seen:
            continue
        seen[path] = len(issues)
        loc = _locate(doc, path, key=err["type"] == "extra_forbidden")
        if err["type"] == "value_error":
            loc = _named_field(doc, path, err["msg"]) or loc
        issues.append(ConfigIssue(loc, format_path(path), _describe(err, path)))
    return None, issues


# --------------------------------------------------------------------------- public API


FILE_FIELDS: tuple[Path_, ...] = (("render", "ocio", "config"),)
"""Fields that name an input file: a relative path written in a YAML file is relative to
that file's folder (as `extends:` is); given with `--set`, to the working directory."""


def _resolve_files(doc: Document) -> None:
    """Rewrite relative paths of `FILE_FIELDS` against the file each value came from."""
    for key in FILE_FIELDS:
        node = doc.data
        for part in key[:-1]:
            node = node.get(part) if isinstance(node, dict) else None
        value = node.get(key[-1]) if isinstance(node, dict) else None
        where = doc.values.get(key)
        if (not isinstance(value, str) or "://" in value or not value or where is None
                or Path(value).is_absolute() or not Path(where.file).is_file()):
            continue
        node[key[-1]] = str(Path(where.file).parent / value)


def load_document(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Document:
    issues: list[ConfigIssue] = []
    path = Path(path)
    doc = _load_file(path, issues, (), str(path))
    if doc is None:
        raise ConfigError(issues)
    _resolve_files(doc)
    for i, text in enumerate(overrides):
        odoc = parse_override(text, i, issues)
        if odoc is not None:
            doc = _merge(doc, odoc)
    if issues:
        raise ConfigError(issues)
    return doc


def load(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Load, merge, override and validate a config; raises ConfigError listing every issue."""
    doc = load_document(path, overrides)
    config, issues = validate_document(doc)
    if issues:
        raise ConfigError(issues)
    assert config is not None
    return config


def from_dict(data: dict) -> Config:
    """Validate a plain dict (tests, programmatic use); raises ConfigError."""
    doc = Document(data, {(): Location("<dict>", 1, 1)}, {})
    config, issues = validate_document(doc)
    if issues:
        raise ConfigError(issues)
    assert config is not None
    return config


def _plain(value):
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def to_dict(config: Config) -> dict:
    """Plain data (enums as strings, tuples as lists) that validates back to `config`."""
    return _plain(config.model_dump(mode="python"))


def to_yaml(config: Config) -> str:
    return yaml.safe_dump(to_dict(config), sort_keys=False, default_flow_style=None,
                          width=100)


HASH_EXCLUDES = ("output", "regress")
"""Sections that do not decide the pixels: left out of `config_hash`."""


def hashed_config(config: Config, exclude: tuple[str, ...] = HASH_EXCLUDES) -> dict:
    """The plain data `config_hash` hashes: the resolved config without `exclude`."""
    data = {k: v for k, v in to_dict(config).items() if k not in exclude}
    if "render" in data and not data["render"].get("passes", True):
        # No render passes: the files are those of before passes existed; same hash.
        data["render"] = {k: v for k, v in data["render"].items() if k != "passes"}
    return data


def hash_of(data: dict) -> str:
    """`config_hash` of plain data from `hashed_config` (such as a stored copy)."""
    text = json.dumps(data, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def config_hash(config: Config, exclude: tuple[str, ...] = HASH_EXCLUDES) -> str:
    """Hash of everything that decides the pixels (output paths and thresholds excluded)."""
    return hash_of(hashed_config(config, exclude))


_NONFINITE = {math.inf: ".inf", -math.inf: "-.inf"}


def json_safe(data):
    """Plain config data that strict JSON can hold: infinities as YAML writes them
    (``ocean.depth: .inf`` -> ".inf"); NaN never validates. `from_json_safe` undoes it."""
    if isinstance(data, dict):
        return {k: json_safe(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [json_safe(v) for v in data]
    if isinstance(data, float) and data in _NONFINITE:
        return _NONFINITE[data]
    return data


def from_json_safe(data):
    """The plain config data of `json_safe` output (a stored copy) again."""
    if isinstance(data, dict):
        return {k: from_json_safe(v) for k, v in data.items()}
    if isinstance(data, list):
        return [from_json_safe(v) for v in data]
    if isinstance(data, str) and data in (".inf", "-.inf"):
        return math.inf if data == ".inf" else -math.inf
    return data


_ABSENT = object()


def schema_default(path: Path_):
    """The default of the field at `path` (list indices allowed), as plain data."""
    model = _model_at(path[:-1])
    name = path[-1] if path else None
    f = model.model_fields.get(name) if model is not None and isinstance(name, str) else None
    if f is None:
        return _ABSENT
    return _plain(f.get_default(call_default_factory=True))


@dataclass(frozen=True)
class Change:
    """A key whose value differs between two resolved configs (`config_changes`)."""

    key: str
    old: Any  # _ABSENT when the key is new
    new: Any  # _ABSENT when the key is gone

    def __str__(self) -> str:
        if self.old is _ABSENT:
            return f"{self.key} (new key) = {_brief(self.new)}"
        if self.new is _ABSENT:
            return f"{self.key} removed (was {_brief(self.old)})"
        return f"{self.key} {_brief(self.old)} -> {_brief(self.new)}"


def _brief(value) -> str:
    text = json.dumps(value, default=repr)
    return text if len(text) <= 40 else text[:37] + "..."


def config_changes(old: dict, new: dict) -> list[Change]:
    """The keys whose values differ from `old` to `new` (plain data of `hashed_config`,
    or its `json_safe` copy).

    A key that `new` has and `old` lacks is a change only when its value is not the
    schema default: a field added to oceanwarp since `old` was recorded, left at its
    default, is the value `old`'s images were made with. Mappings are compared key by
    key, lists of mappings of the same length item by item (``camera.keys[1].fov``),
    anything else as a value.
    """
    changes: list[Change] = []

    def walk(a, b, path: Path_):
        if isinstance(a, dict) or isinstance(b, dict):
            if a is _ABSENT or b is _ABSENT:  # a whole section added or removed
                a, b = ({} if a is _ABSENT else a), ({} if b is _ABSENT else b)
            if isinstance(a, dict) and isinstance(b, dict):
                for k in [*a, *(k for k in b if k not in a)]:
                    walk(a.get(k, _ABSENT), b.get(k, _ABSENT), (*path, k))
                return
        if (isinstance(a, list) and isinstance(b, list) and len(a) == len(b)
                and all(isinstance(x, dict) for x in (*a, *b))):
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                walk(x, y, (*path, i))
            return
        if a == b:
            return
        if a is _ABSENT and b == json_safe(schema_default(path)):
            return  # a newer field at its default: the value the old images had
        changes.append(Change(format_path(path), a, b))

    walk(json_safe(old), json_safe(new), ())
    return changes

