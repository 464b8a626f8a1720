#!/usr/bin/env python3
"""Regenerates the include lists of the three entry headers of coneflow.

  coneflow/solver.hpp    core, linalg, conic: the conic solver alone (Eigen only)
  coneflow/fem.hpp       solver.hpp + mesh, material, fem: finite elements (Eigen only)
  coneflow/coneflow.hpp  fem.hpp + io, pfem, analysis and every other public header: all of
                         coneflow (CGAL for the particle method's alpha shape and remeshing)

Every header under include/coneflow is listed in exactly one entry, except
  - the entry headers themselves (solver.hpp, fem.hpp, coneflow.hpp),
  - backends/ (external libraries such as CHOLMOD stay opt-in: include them yourself),
  - detail-only headers: any path with a `detail` folder, or a file named `detail_*.hpp`
    (they are reached through the public headers that need them).
A header goes to the lowest entry that holds its layer, unless it reaches a CGAL header
(directly or through the coneflow headers it includes): such a header goes to coneflow.hpp
only, so solver.hpp and fem.hpp never need CGAL. New headers are picked up automatically; a
folder outside the known layers goes to coneflow.hpp, last, with a warning.
Headers are grouped by layer, bottom up, alphabetical in a layer.

Only the lines between the BEGIN/END markers are rewritten; the rest of each file (its
documentation) is kept. Standard library only; runs with any python3.

  tools/update_umbrella.py              rewrite the three entry headers in place
  tools/update_umbrella.py --check      exit 1 (and show a diff) if one of them is stale
  tools/update_umbrella.py --output D   write the three files into folder D instead
"""

import argparse
import os
import re
import sys

from generated_file import check_or_write, read_or_empty, repo_root

LAYERS = ["core", "linalg", "conic", "mesh", "material", "fem", "io", "pfem", "analysis"]
EXCLUDED_FOLDERS = {"backends"}
BEGIN = "// BEGIN generated include list (tools/update_umbrella.py)"
END = "// END generated include list"

# The entries, smallest first: (file, the entry it builds on, the layers it adds, summary).
ENTRIES = [
    ("solver.hpp", None, ["core", "linalg", "conic"],
     "The conic solver: core types and errors, the sparse SPD backends (linalg/) and the\n"
     "/// interior-point method with its cones, problem, settings and CBF files (conic/).\n"
     "/// Needs Eigen 3.4 only (no CGAL)."),
    ("fem.hpp", "solver.hpp", ["mesh", "material", "fem"],
     "The finite elements: everything of coneflow/solver.hpp plus tetrahedral meshes and\n"
     "/// readers (mesh/), the yield cones (material/) and the Hellinger-Reissner step with its\n"
     "/// incremental solver, loads, supports and contact (fem/). Needs Eigen 3.4 only (no CGAL)."),
    ("coneflow.hpp", "fem.hpp", None,
     "The umbrella header: all of coneflow, i.e. coneflow/fem.hpp plus output files (io/), the\n"
     "/// particle finite element method (pfem/) and the analyses (analysis/), and any header\n"
     "/// that needs CGAL. Needs Eigen 3.4 and CGAL 5.5. The opt-in backends/ (e.g.\n"
     "/// coneflow/backends/cholmod.hpp, an external library) are not included."),
]
ENTRY_FILES = {name for name, _, _, _ in ENTRIES}

TEMPLATE = """// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// {summary}
///
/// The list below is maintained by tools/update_umbrella.py and checked in CI; the amalgamated
/// single_include/coneflow/{name} is generated from this file by tools/amalgamate.py.

{begin}
{end}
"""

INCLUDE = re.compile(r'^\s*#\s*include\s*(?:"([^"]+)"|<([^>]+)>)', re.MULTILINE)


def is_listed(rel):
    """rel: path below include/coneflow, with '/' separators."""
    parts = rel.split("/")
    if rel in ENTRY_FILES:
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


class CgalScan:
    """Whether a header reaches a CGAL header, following its coneflow/ includes."""

    def __init__(self, include_dir):
        self.include_dir = include_dir
        self.memo = {}

    def needs_cgal(self, rel, stack=()):
        if rel in self.memo:
            return self.memo[rel]
        if rel in stack:  # an include cycle: #pragma once breaks it, so do we
            return False
        path = os.path.join(self.include_dir, "coneflow", *rel.split("/"))
        text = read_or_empty(path)
        result = False
        for match in INCLUDE.finditer(text):
            target = match.group(1) or match.group(2)
            if target.startswith("CGAL/"):
                result = True
            elif target.startswith("coneflow/"):
                result = self.needs_cgal(target[len("coneflow/"):], stack + (rel,)) or result
        self.memo[rel] = result
        return result


def layer_of(rel):
    parts = rel.split("/")
    return parts[0] if len(parts) > 1 else "(top level)"


def layer_key(rel):
    layer = layer_of(rel)
    rank = LAYERS.index(layer) if layer in LAYERS else len(LAYERS)
    return (rank, layer, rel)


def assign(headers, scan):
    """{entry file: [headers]}: each header in the smallest entry that may hold it."""
    lists = {name: [] for name in ENTRY_FILES}
    for rel in headers:
        target = "coneflow.hpp"
        if not scan.needs_cgal(rel):
            for name, _, layers, _ in ENTRIES:
                if layers is not None and layer_of(rel) in layers:
                    target = name
                    break
        lists[target].append(rel)
    return lists


def include_block(base, headers, warn):
    lines = [BEGIN]
    if base:
        lines.append('#include "coneflow/%s"' % base)
    current = None
    for rel in sorted(headers, key=layer_key):
        layer = layer_of(rel)
        if layer != current:
            if warn and layer not in LAYERS:
                sys.stderr.write(
                    "update_umbrella.py: warning: %s is outside the known layers %s\n"
                    % (rel, ", ".join(LAYERS)))
            lines.append("")
            lines.append("// %s" % layer)
            current = layer
        lines.append('#include "coneflow/%s"' % rel)
    lines.append(END)
    return "\n".join(lines)


def render(name, summary, existing, base, headers, warn):
    if not existing:
        existing = TEMPLATE.format(summary=summary, name=name, begin=BEGIN, end=END)
    begin = existing.find(BEGIN)
    end = existing.find(END)
    if begin < 0 or end < begin:
        raise SystemExit(
            "update_umbrella.py: include/coneflow/%s lacks the markers\n  %s\n  %s\n"
            "put them where the include list belongs" % (name, BEGIN, END))
    return existing[:begin] + include_block(base, headers, warn) + existing[end + len(END):]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=repo_root(), help="repository root")
    parser.add_argument("--output", help="write the entry headers into this folder instead")
    parser.add_argument("--check", action="store_true",
                        help="do not write; exit 1 if an entry header is stale")
    args = parser.parse_args()

    include_dir = os.path.join(args.root, "include")
    lists = assign(collect(include_dir), CgalScan(include_dir))
    status = 0
    for name, base, _, summary in ENTRIES:
        path = os.path.join(include_dir, "coneflow", name)
        existing = read_or_empty(path)
        text = render(name, summary, existing, base, lists[name], name == "coneflow.hpp")
        target = os.path.join(args.output, name) if args.output else path
        status = max(status, check_or_write("update_umbrella.py", target, text, args.root,
                                            args.check))
    return status


if __name__ == "__main__":
    sys.exit(main())
