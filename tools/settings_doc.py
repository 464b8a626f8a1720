#!/usr/bin/env python3
"""Writes docs/settings.md, the table of every setting, from the Settings structs themselves.

For each struct listed in STRUCTS it reads the fields (type, name, default), their Doxygen
comments (the `///` lines above a field or its trailing `///<`), and what validate() allows: the
third argument of each detail::throw_invalid("Struct.field", value, "allowed") call (the conic
Settings' positive("field", ...) helper means "a finite number > 0"). The unit is the first
[unit] of the comment or the allowed text, or the name's suffix (_s, _deg). So the page cannot
drift from the code: CTest settings_doc_fresh runs this with --check.

  tools/settings_doc.py            rewrite docs/settings.md
  tools/settings_doc.py --check    exit 1 (with a diff) if docs/settings.md is stale
"""

import argparse
import os
import re
import sys

from generated_file import check_or_write, repo_root

# (header below include/coneflow, struct, what it sets), in the order of the page.
STRUCTS = [
    ("pfem/simulation_settings.hpp", "SimulationSettings",
     "A PFEM run: `Simulation<Order, Yield, Backend>(body, settings)` (pfem/simulation.hpp)."),
    ("pfem/alpha_shape.hpp", "AlphaShapeSettings",
     "The boundary recognition `alpha_shape(points, settings)` when called on its own "
     "(a Simulation fills it from its alpha and characteristic_length)."),
    ("pfem/remesh.hpp", "RemeshSettings",
     "The remeshing of the recognised domain (`SimulationSettings::remesh`)."),
    ("pfem/rigid_wall.hpp", "WallContactSettings",
     "Which nodes become contact candidates of the rigid walls."),
    ("fem/step_problem.hpp", "StepSettings",
     "One Hellinger-Reissner step (`IncrementalSolver`, `build_step_problem`); a Simulation "
     "makes them from its own settings."),
    ("conic/settings.hpp", "Settings",
     "The interior-point method: `solve(problem, settings)` and `SimulationSettings::ipm`."),
]

FIELD = re.compile(
    r"^\s*(?P<type>[A-Za-z_][\w:<>]*)\s+(?P<name>[a-z_][a-z0-9_]*)\s*=\s*(?P<default>[^;]+);"
    r"\s*(?:///<\s*(?P<trail>.*))?$")
NESTED = re.compile(r"^\s*(?P<type>[A-Z]\w*)\s+(?P<name>[a-z_][a-z0-9_]*)\s*;\s*(?:///<\s*(?P<trail>.*))?$")
THROW = re.compile(r'throw_invalid\(\s*"(?P<struct>\w+)\.(?P<field>\w+)"\s*,.*?,\s*(?P<allowed>"[^;]*?")\s*\)\s*;',
                   re.DOTALL)
POSITIVE = re.compile(r'positive\(\s*"(?P<field>\w+)"')
UNIT = re.compile(r"\[(s|m|Pa|kPa|m/s|m/s\^2|degrees|kg/m\^3|N|rad)\]")


def struct_body(text, name):
    match = re.search(r"^struct %s\s*\{" % re.escape(name), text, re.MULTILINE)
    if not match:
        raise SystemExit("settings_doc.py: struct %s not found" % name)
    depth = 0
    for k in range(match.end() - 1, len(text)):
        if text[k] == "{":
            depth += 1
        elif text[k] == "}":
            depth -= 1
            if depth == 0:
                return text[match.end():k]
    raise SystemExit("settings_doc.py: struct %s is not closed" % name)


def join_string_literals(expr):
    return "".join(re.findall(r'"([^"]*)"', expr))


def clean(text):
    text = re.sub(r"\s+", " ", text).strip()
    return text.replace("|", "\\|")


def fields_of(body, struct):
    allowed = {}
    for match in THROW.finditer(body):
        if match.group("struct") == struct:
            allowed.setdefault(match.group("field"), join_string_literals(match.group("allowed")))
    for match in POSITIVE.finditer(body):
        allowed.setdefault(match.group("field"), "a finite number > 0")
    rows = []
    doc = []
    depth = 0
    for line in body.splitlines():
        stripped = line.strip()
        if depth == 0 and stripped.startswith("///") and not stripped.startswith("///<"):
            doc.append(stripped[3:].strip())
            continue
        if depth == 0:
            match = FIELD.match(line) or NESTED.match(line)
            if match and "(" not in line.split("=")[0]:
                default = match.groupdict().get("default")
                text = " ".join(doc + ([match.group("trail")] if match.group("trail") else []))
                rows.append((match.group("type"), match.group("name"),
                             default.strip() if default else "(its defaults)", text,
                             allowed.get(match.group("name"), "")))
        depth += line.count("{") - line.count("}")
        doc = []
    return rows


def unit_of(name, text, allowed):
    match = UNIT.search(text) or UNIT.search(allowed)
    if match:
        return match.group(1)
    if name.endswith("_s"):
        return "s"
    if name.endswith("_deg"):
        return "degrees"
    return "-"


def render(root):
    out = [
        "# Settings",
        "",
        "Every setting of coneflow, with its default, unit and allowed range. This page is",
        "generated from the Settings structs of the headers by `python3 tools/settings_doc.py`",
        "(and checked by the CTest `settings_doc_fresh`), so it says what the code does: the",
        "default is the field's initialiser, *allowed* is what `validate()` accepts (a value",
        "outside it throws `coneflow::Error` naming the field, the value and this text; empty:",
        "not checked), *unit* is the one the comment states (`-`: none).",
        "",
    ]
    for header, struct, what in STRUCTS:
        with open(os.path.join(root, "include", "coneflow", header), encoding="utf-8") as f:
            text = f.read()
        rows = fields_of(struct_body(text, struct), struct)
        out += ["## %s" % struct, "", "`#include <coneflow/%s>`. %s" % (header, what), "",
                "| setting | type | default | unit | allowed | meaning |",
                "|---|---|---|---|---|---|"]
        for type_, name, default, doc, allowed in rows:
            out.append("| `%s` | `%s` | `%s` | %s | %s | %s |" % (
                name, type_, clean(default), unit_of(name, doc, allowed), clean(allowed),
                clean(doc)))
        out.append("")
    return "\n".join(out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=repo_root())
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    target = os.path.join(args.root, "docs", "settings.md")
    return check_or_write("settings_doc.py", target, render(args.root), args.root, args.check)


if __name__ == "__main__":
    sys.exit(main())
