"""``gripmpc scenario list`` and ``gripmpc scenario show NAME|FILE``: the shipped scenarios, and every field
of one with its value, default, unit and documented range.

The field descriptions come from :func:`gripmpc.config_fields.describe_fields`, which reads the comments
beside the scenario's dataclass fields: the one source of the docs' field reference too.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import textwrap
from pathlib import Path

from gripmpc.cli.catalog import scenario_folder, shipped_scenarios, shipped_specs
from gripmpc.cli.common import add_json_option, print_json, text_table
from gripmpc.config_fields import did_you_mean

DOC_WIDTH = 60
"""Characters of a field's description in the ``scenario show`` table (the whole text with FIELD...)."""

CELL_WIDTH = 14
"""Characters of a value, default or unit in the ``scenario show`` table (all of it with FIELD...)."""


def header_comment(path: Path) -> str:
    """The comment block at the top of a scenario file, joined into one paragraph ("" if none)."""
    lines = []
    for line in Path(path).read_text().splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    return " ".join(" ".join(lines).split())


def first_sentence(text: str) -> str:
    """Up to the first full stop that ends a sentence (``0.8 kg`` does not)."""
    match = re.match(r"(.+?\.)(\s|$)", text)
    return match.group(1) if match else text


def format_value(value) -> str:
    """A field's value as YAML and ``--set`` write it: ``null``, ``true``, ``0.00833333``, ``lstm``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    if isinstance(value, int | str):
        return str(value)
    return json.dumps(_plain(value))


def _plain(value):
    """A JSON-ready copy of a field's value (dataclasses as dicts)."""
    import dataclasses as dc

    if dc.is_dataclass(value) and not isinstance(value, type):
        return {k: _plain(v) for k, v in dc.asdict(value).items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def _short(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 1].rstrip() + "…"


def scenario_fields(scenario) -> list[dict]:
    """Every leaf field of ``scenario``: path, type, value, default, unit, range, doc (dicts, in order)."""
    from gripmpc.config_fields import describe_fields
    from gripmpc.sim.scenario import HandoverScenario

    defaults = describe_fields(HandoverScenario)
    values = {f.path: f.default for f in describe_fields(HandoverScenario, defaults=scenario)}
    return [
        {
            "path": f.path,
            "type": f.type,
            "value": _plain(values.get(f.path)),
            "default": _plain(f.default),
            "unit": f.unit,
            "range": f.range,
            "doc": f.doc,
        }
        for f in defaults
    ]


def _selected(fields: list[dict], prefixes: list[str]) -> list[dict]:
    """The fields whose path is one of ``prefixes`` or lies under one (``taker.human`` -> its fields)."""
    if not prefixes:
        return fields
    chosen = [f for f in fields if any(f["path"] == p or f["path"].startswith(p + ".") for p in prefixes)]
    if not chosen:
        groups = sorted({f["path"].split(".")[0] for f in fields})
        paths = [f["path"] for f in fields]
        hints = "".join(did_you_mean(p, paths) or did_you_mean(p, groups) for p in prefixes[:1])
        raise ValueError(f"scenario show: no field {', '.join(prefixes)}{hints}")
    return chosen


def show_lines(name: str, description: str, fields: list[dict], *, full: bool) -> list[str]:
    """The ``scenario show`` page: what the scenario is, then one row per field (``*``: differs from the
    default); ``full``: each field's whole description on the lines under it."""
    changed = sum(f["value"] != f["default"] for f in fields)
    lines = textwrap.wrap(f"scenario {name}" + (f": {description}" if description else ""), 110)
    lines.append(
        f"{len(fields)} fields, {changed} set other than the default (*); set one with --set FIELD=VALUE "
        "(a dotted FIELD for a nested one)"
    )
    rows = []
    cell = (lambda text: text) if full else (lambda text: _short(text, CELL_WIDTH))
    for f in fields:
        mark = " *" if f["value"] != f["default"] else ""
        rows.append(
            [
                f["path"],
                cell(format_value(f["value"])) + mark,
                cell(format_value(f["default"])),
                cell(f["unit"] or "-"),
                f["range"] or "-",
                "" if full else _short(first_sentence(f["doc"]), DOC_WIDTH),
            ]
        )
    table = text_table(rows, ["field", "value", "default", "unit", "range", "" if full else "description"])
    if not full:
        return lines + table
    out = lines + table[:1]
    for line, f in zip(table[1:], fields, strict=True):
        out.append(line)
        out += textwrap.wrap(f["doc"], 100, initial_indent="      ", subsequent_indent="      ")
    return out


def run_list(args: argparse.Namespace) -> int:
    folder = scenario_folder()
    entries = []
    for name in shipped_scenarios():
        path = folder / f"{name}.yaml"
        entries.append({"name": name, "path": str(path), "description": header_comment(path)})
    if args.json:
        print_json({"scenarios": entries, "campaign_specs": shipped_specs()})
        return 0
    rows = [[e["name"], first_sentence(e["description"])] for e in entries]
    print(f"{len(entries)} shipped scenarios (gripmpc simulate --scenario NAME):")
    print("\n".join(text_table(rows, ["name", "what it is"])))
    print("gripmpc scenario show NAME lists every field of one: value, default, unit, documented range")
    print(f"campaign specs (gripmpc campaign NAME): {', '.join(shipped_specs())}")
    return 0


def run_show(args: argparse.Namespace) -> int:
    from gripmpc.sim.scenario import load_scenario

    scenario = load_scenario(args.scenario, overrides=args.set)
    if args.scenario is None:
        name, description = "(the built-in defaults)", ""
    else:
        from gripmpc.sim.scenario import resolve_scenario_file

        path = resolve_scenario_file(args.scenario)
        name = str(args.scenario) if path.parent != scenario_folder() else path.stem
        name += f" ({path})"
        description = header_comment(path)
    fields = _selected(scenario_fields(scenario), args.fields)
    if args.json:
        print_json({"scenario": name, "description": description, "fields": fields})
        return 0
    print("\n".join(show_lines(name, description, fields, full=bool(args.fields))))
    return 0


def add_scenario_parser(commands) -> None:
    """``gripmpc scenario list`` and ``gripmpc scenario show``."""
    scenario = commands.add_parser(
        "scenario", help="the shipped scenarios, and every field of one (value, default, unit, range)"
    )
    actions = scenario.add_subparsers(dest="action", required=True)
    listing = actions.add_parser("list", help="the shipped scenarios, each with what it is")
    add_json_option(listing, "the scenarios (name, file, description)")
    listing.set_defaults(run=run_list)

    show = actions.add_parser(
        "show",
        help="every field of a scenario: its value, default, unit and documented range",
        description="Every field of a scenario (a shipped name, a YAML file, or the built-in defaults): its "
        "value, its default, its unit and its documented range, from the comments beside the fields in the "
        "code. With FIELD..., only those fields (or groups, e.g. taker.human), each with its whole "
        "description.",
    )
    show.add_argument(
        "scenario",
        nargs="?",
        metavar="NAME|FILE",
        help="a shipped scenario (" + ", ".join(shipped_scenarios()) + ") or a scenario YAML file "
        "(default: the built-in defaults)",
    )
    show.add_argument(
        "fields", nargs="*", metavar="FIELD", help="show only these fields or groups, described in full"
    )
    show.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a field first, as gripmpc simulate --set does (repeatable)",
    )
    add_json_option(show, "the fields (path, type, value, default, unit, range, doc)")
    show.set_defaults(run=run_show)
