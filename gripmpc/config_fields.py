"""The fields of a config: path, type, default, unit and documented range, read from the config's own source.

One source for every place that describes a setting (``gripmpc scenario show``, ``--help``, the docs' field
reference): the comment written beside (or just above) each dataclass field, as in::

    # Endpoint stiffness of the arm [N/m] ...; 200-2000 (Mussa-Ivaldi et al. 1985).
    stiffness: float = 500.0
    close_force: float = 0.8  # squeeze [N] per finger while the fingers close; 0.3-2

The unit is the first bracketed text that is not a number or a citation (``[N/m]``; ``[-]`` for a ratio), the
documented range the first ``a-b`` (or ``a ... b``) pair of numbers; the field's own comment is read before a
block above it (which may speak of a group of fields). Nested dataclasses are walked (their fields are listed
under the parent's name, ``taker.human.stiffness``), and so are config classes that list ``__fields__``
(pydrake's ``MultibodyPlantConfig``, ``SimulatorConfig``), whose attributes carry their own docstrings.
Defaults are read from an instance of the root config, so a parent that overrides a nested default (the
scenario's 1 ms plant step) shows its own value. Standard library only.

Examples:
    from gripmpc.config_fields import describe_fields
    for f in describe_fields(HandoverScenario):
        print(f.path, f.default, f.unit, f.range)
"""

from __future__ import annotations

import ast
import dataclasses as dc
import difflib
import functools
import inspect
import io
import re
import textwrap
import tokenize
import types
import typing

_NUMBER = r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?"
_RANGE = re.compile(
    rf"(?<![\w.])({_NUMBER})\s*(?:-|–|\.\.\.)\s*(?:[a-z]+\s+)?({_NUMBER})(?!\w|\.\d)", re.IGNORECASE
)
_UNIT = re.compile(r"\[(?![^\]]*et al)([^\]\d(\s,][^\]]*)\]")


@dc.dataclass(frozen=True)
class FieldDoc:
    """What a config says of one of its fields.

    Attributes:
        path: dotted path from the root config, e.g. ``"taker.human.stiffness"``.
        type: the annotation as written, e.g. ``"float"``, ``"float | None"``.
        default: the root config's default value (a plain Python value; nested configs are listed by field).
        unit: e.g. ``"N/m"``; ``""`` where the comment gives none.
        range: the documented range, e.g. ``"200-2000"`` (also for ``fast 0.3 ... slow 0.8``: ``"0.3-0.8"``);
            ``""`` where none is documented.
        bounds: the documented range as numbers ``(low, high)``, or None.
        doc: the field's comment (or docstring), joined into one paragraph.
    """

    path: str
    type: str
    default: object
    unit: str
    range: str
    bounds: tuple[float, float] | None
    doc: str


def did_you_mean(name: str, choices, prefix: str = "") -> str:
    """``"; did you mean X?"`` for the choice nearest to ``name`` (``X`` after ``prefix``), else ``""``."""
    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=1, cutoff=0.6)
    return f"; did you mean {prefix}{close[0]}?" if close else ""


def documented_range(doc: str) -> tuple[str, tuple[float, float] | None]:
    """The first ``a-b`` / ``a ... b`` range in a comment: ("low-high", (low, high)), or ("", None)."""
    match = _RANGE.search(doc)
    if match is None:
        return "", None
    low, high = float(match.group(1)), float(match.group(2))
    if low > high:
        return "", None
    first, last = match.group(1).lstrip("+"), match.group(2).lstrip("+")
    return f"{first} to {last}" if first.startswith("-") else f"{first}-{last}", (low, high)


def documented_unit(doc: str) -> str:
    """The first bracketed text in a field's comment that is not a number or interval (``[N/m]`` -> "N/m")."""
    match = _UNIT.search(doc)
    return match.group(1).strip() if match else ""


def describe_fields(schema: type, *, defaults: object | None = None, prefix: str = "") -> list[FieldDoc]:
    """Every leaf field of ``schema`` (nested configs walked depth first, in declaration order).

    Args:
        schema: a dataclass type, or a class listing ``__fields__`` (pydrake's config structs).
        defaults: the instance whose values are the defaults; ``schema()`` when None.
        prefix: prepended to every path (``"taker.human."``).

    Raises:
        ValueError: if ``schema`` is neither a dataclass nor a class with ``__fields__``.
    """
    if defaults is None:
        defaults = schema()
    if dc.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        docs = _field_comments(schema)
        entries = [(f.name, hints.get(f.name, f.type), docs.get(f.name, ("", ""))) for f in dc.fields(schema)]
    elif hasattr(schema, "__fields__"):
        entries = [(f.name, f.type, (_attribute_doc(schema, f.name), "")) for f in schema.__fields__]
    else:
        raise ValueError(f"describe_fields: {schema!r} is neither a dataclass nor a config with __fields__")
    out = []
    for name, annotation, (own, above) in entries:
        value = getattr(defaults, name)
        nested = _config_type(annotation)
        if nested is not None and value is not None:
            out += describe_fields(nested, defaults=value, prefix=f"{prefix}{name}.")
            continue
        # A field's own comment speaks first; a block above may describe a group of fields.
        text, bounds = documented_range(own)
        if bounds is None:
            text, bounds = documented_range(above)
        out.append(
            FieldDoc(
                path=prefix + name,
                type=_type_name(annotation),
                default=value,
                unit=documented_unit(own) or documented_unit(above),
                range=text,
                bounds=bounds,
                doc=" ".join(part for part in (above, own) if part),
            )
        )
    return out


def _config_type(annotation) -> type | None:
    """The config class an annotation names (``X`` or ``X | None``), or None for a plain value."""
    union = isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union
    for candidate in (annotation, *(typing.get_args(annotation) if union else ())):
        if isinstance(candidate, type) and (dc.is_dataclass(candidate) or hasattr(candidate, "__fields__")):
            return candidate
    return None


def _type_name(annotation) -> str:
    if isinstance(annotation, str):
        return annotation
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        return " | ".join(_type_name(a) for a in typing.get_args(annotation))
    if annotation is type(None):
        return "None"
    if typing.get_origin(annotation) is not None:
        return str(annotation).replace("typing.", "")
    return getattr(annotation, "__name__", str(annotation))


def _attribute_doc(schema: type, name: str) -> str:
    doc = inspect.getdoc(getattr(schema, name, None)) or ""
    return " ".join(doc.split("\n\n")[0].split())


@functools.cache
def _field_comments(schema: type) -> dict[str, tuple[str, str]]:
    """Field name -> (its own comment, the comment block above it): the trailing ``#`` comment and a string
    literal just below the field (an attribute docstring), and the ``#`` lines just above it."""
    try:
        source = textwrap.dedent(inspect.getsource(schema))
    except (OSError, TypeError):
        return {}
    comments = {}  # line -> comment text
    code_lines = set()
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            comments[token.start[0]] = token.string.lstrip("#").strip()
        elif token.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT):
            code_lines.update(range(token.start[0], token.end[0] + 1))
    body = ast.parse(source).body[0].body
    out = {}
    for i, node in enumerate(body):
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        above = []
        line = node.lineno - 1
        while line in comments and line not in code_lines:
            above.insert(0, comments[line])
            line -= 1
        own = [comments[n] for n in range(node.lineno, node.end_lineno + 1) if n in comments]
        following = body[i + 1] if i + 1 < len(body) else None
        if (
            isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            own.append(following.value.value)
        out[node.target.id] = (" ".join(" ".join(own).split()), " ".join(" ".join(above).split()))
    return out
