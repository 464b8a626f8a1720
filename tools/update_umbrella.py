#!/usr/bin/env python3
"""Regenerates the include list of include/coneflow/coneflow.hpp, the umbrella header.

Every header under include/coneflow is listed, except
  - coneflow.hpp itself,
  - backends/ (external libraries such as CHOLMOD stay opt-in: include them yourself),
  - detail-only headers: any path with a `detail` folder, or a file named `detail_*.hpp`
    (they are reached through the public headers that need them).
Headers are grouped by layer, bottom up: core, linalg, conic, mesh, material, fem, io, pfem,
analysis (a folder outside that list goes last, with a warning), alphabetical in a layer.

Only the lines between the BEGIN/END markers are rewritten; the rest of the file (its
documentation) is kept. Standard library only; runs with any python3.

  tools/update_umbrella.py              rewrite include/coneflow/coneflow.hpp in place
  tools/update_umbrella.py --check      exit 1 (and show a diff) if the file is stale
  tools/update_umbrella.py --output F   write the result to F instead
"""

import argparse
import os
import sys

from generated_file import check_or_write, read_or_empty, repo_root

LAYERS = ["core", "linalg", "conic", "mesh", "material", "fem", "io", "pfem", "analysis"]
EXCLUDED_FOLDERS = {"backends"}
BEGIN = "// BEGIN generated include list (tools/update_umbrella.py)"
END = "// END generated include list"

TEMPLATE = """#pragma once
/// @file
/// The umbrella header: one include for all of coneflow (except the opt-in backends/, e.g.
/// coneflow/backends/cholmod.hpp, which need an external library).
///
/// The list below is maintained by tools/update_umbrella.py and checked in CI; the amalgamated
/// single_include/coneflow/coneflow.hpp is generated from this file by tools/amalgamate.py.

{begin}
{end}
"""


def is_listed(rel):
    """rel: path below include/coneflow, with '/' separators."""
    parts = rel.split("/")
    if rel == "coneflow.hpp":
        return False
    if parts[0] in EXCLUDED_FOLDERS:
        return False
    if "detail" in parts[:-1] or parts[-1].startswith("detail_"):
        return False
    return True


def collect(include_dir):
    root = os.path.join(include_dir, "coneflow")
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for name in sorted(filenames):
            if not name.endswith(".hpp"):
                continue
            rel = os.path.relpath(os.path.join(dirpath, name), root).replace(os.sep, "/")
            if is_listed(rel):
                found.append(rel)
    return found


def layer_key(rel):
    parts = rel.split("/")
    layer = parts[0] if len(parts) > 1 else ""
    rank = LAYERS.index(layer) if layer in LAYERS else len(LAYERS)
    return (rank, layer, rel)


def include_block(headers):
    lines = [BEGIN]
    current = None
    for rel in sorted(headers, key=layer_key):
        parts = rel.split("/")
        layer = parts[0] if len(parts) > 1 else "(top level)"
        if layer != current:
            if layer not in LAYERS:
                sys.stderr.write(
                    "update_umbrella.py: warning: %s is outside the known layers %s\n"
                    % (rel, ", ".join(LAYERS)))
            if current is not None:
                lines.append("")
            lines.append("// %s" % layer)
            current = layer
        lines.append('#include "coneflow/%s"' % rel)
    lines.append(END)
    return "\n".join(lines)


def render(existing, headers):
    if existing is None:
        existing = TEMPLATE.format(begin=BEGIN, end=END)
    begin = existing.find(BEGIN)
    end = existing.find(END)
    if begin < 0 or end < begin:
        raise SystemExit(
            "update_umbrella.py: include/coneflow/coneflow.hpp lacks the markers\n  %s\n  %s\n"
            "put them where the include list belongs" % (BEGIN, END))
    return existing[:begin] + include_block(headers) + existing[end + len(END):]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=repo_root(), help="repository root")
    parser.add_argument("--output", help="write here instead of include/coneflow/coneflow.hpp")
    parser.add_argument("--check", action="store_true",
                        help="do not write; exit 1 if coneflow.hpp is stale")
    args = parser.parse_args()

    include_dir = os.path.join(args.root, "include")
    umbrella = os.path.join(include_dir, "coneflow", "coneflow.hpp")
    existing = read_or_empty(umbrella) if os.path.exists(umbrella) else None
    text = render(existing, collect(include_dir))
    return check_or_write("update_umbrella.py", args.output or umbrella, text, args.root,
                          args.check)

if __name__ == "__main__":
    sys.exit(main())
