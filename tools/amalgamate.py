#!/usr/bin/env python3
"""Builds the single headers single_include/coneflow/{solver,fem,coneflow}.hpp from include/.

One single header per entry header (see tools/update_umbrella.py): starting at
include/coneflow/<entry>, every `#include "coneflow/..."` (or <coneflow/...>) is replaced by the
text of that header, depth first, each header once (a later include of an already inlined header
is dropped). `#pragma once` of inlined headers is removed and each inlined header is wrapped in
an include guard of its own (CONEFLOW_SINGLE_<PATH>), so a program may include two of the single
headers (solver.hpp and coneflow.hpp, say) without redefinitions. The SPDX line of each header
is dropped; the result has one of its own. System includes (<Eigen/Core>, <vector>, ...) stay as
they are. The output is deterministic (no dates, no absolute paths), so CI can regenerate it and
compare.

Standard library only; runs with any python3.

  tools/amalgamate.py                 write single_include/coneflow/{solver,fem,coneflow}.hpp
  tools/amalgamate.py --output D      write the three files into folder D instead
  tools/amalgamate.py --check         exit 1 (and show a short diff) if one is stale
"""

import argparse
import os
import re
import sys

from generated_file import check_or_write, repo_root

INCLUDE = re.compile(r'^\s*#\s*include\s*(?:"(coneflow/[^"]+)"|<(coneflow/[^>]+)>)')
PRAGMA_ONCE = re.compile(r"^\s*#\s*pragma\s+once\b")
SPDX = re.compile(r"^\s*//\s*SPDX-License-Identifier:")
IF_OPEN = re.compile(r"^\s*#\s*if(n?def)?\b")
IF_CLOSE = re.compile(r"^\s*#\s*endif\b")
VERSION = re.compile(r"project\s*\(\s*coneflow\s+VERSION\s+([0-9.]+)", re.IGNORECASE)
DEFAULT_OUTPUT = os.path.join("single_include", "coneflow")
# The entry headers, each amalgamated on its own, with what it needs besides Eigen.
ENTRIES = [("solver.hpp", "Eigen 3.4 (no CGAL)"),
           ("fem.hpp", "Eigen 3.4 (no CGAL)"),
           ("coneflow.hpp", "Eigen 3.4 and CGAL 5.5")]


def project_version(root):
    try:
        with open(os.path.join(root, "CMakeLists.txt"), encoding="utf-8") as f:
            match = VERSION.search(f.read())
        return match.group(1) if match else "unknown"
    except OSError:
        return "unknown"


class Amalgamator:
    def __init__(self, include_dir):
        self.include_dir = include_dir
        self.done = set()
        self.out = []

    def emit_file(self, rel):
        path = os.path.join(self.include_dir, *rel.split("/"))
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
        guard = "CONEFLOW_SINGLE_" + re.sub(r"[^A-Za-z0-9]", "_", rel).upper()
        self.out.append("// ---- begin %s ----" % rel)
        self.out.append("#ifndef %s" % guard)
        self.out.append("#define %s" % guard)
        depth = 0
        for number, line in enumerate(lines, 1):
            if PRAGMA_ONCE.match(line) or SPDX.match(line):
                continue
            if IF_OPEN.match(line):
                depth += 1
            elif IF_CLOSE.match(line):
                depth -= 1
            match = INCLUDE.match(line)
            if not match:
                self.out.append(line)
                continue
            target = match.group(1) or match.group(2)
            if target in self.done:
                continue
            if not os.path.isfile(os.path.join(self.include_dir, *target.split("/"))):
                raise SystemExit("amalgamate.py: %s:%d includes %s, which does not exist"
                                 % (rel, number, target))
            if depth > 0:
                # Inlined once, inside a conditional: a later unconditional include of the same
                # header would find it already "done". Say so; the layout rules make it rare.
                sys.stderr.write("amalgamate.py: warning: %s:%d includes %s inside #if\n"
                                 % (rel, number, target))
            self.done.add(target)
            self.emit_file(target)
        self.out.append("#endif  // %s" % guard)
        self.out.append("// ---- end %s ----" % rel)


def build(root, entry, needs):
    include_dir = os.path.join(root, "include")
    top = "coneflow/" + entry
    if not os.path.isfile(os.path.join(include_dir, *top.split("/"))):
        raise SystemExit("amalgamate.py: include/%s does not exist (run tools/update_umbrella.py)"
                         % top)
    amalgamator = Amalgamator(include_dir)
    amalgamator.done.add(top)
    amalgamator.emit_file(top)
    banner = [
        "// SPDX-License-Identifier: GPL-3.0-or-later",
        "// coneflow %s: single-header distribution of coneflow/%s." % (project_version(root), entry),
        "// Copyright the coneflow authors; GNU General Public License version 3 or later (LICENSE).",
        "//",
        "// GENERATED FILE, DO NOT EDIT. Made by tools/amalgamate.py from include/coneflow/",
        "// %s and the %d headers it reaches; edit those and rerun the script."
        % (entry, len(amalgamator.done) - 1),
        "// Needs %s on the include path." % needs,
        "// The opt-in backends (coneflow/backends/*.hpp) are not part of it.",
        "#pragma once",
        "",
    ]
    return "\n".join(banner + amalgamator.out) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=repo_root(), help="repository root")
    parser.add_argument("--output", help="output folder (default %s)" % DEFAULT_OUTPUT)
    parser.add_argument("--check", action="store_true",
                        help="do not write; exit 1 if a checked-in single header is stale")
    args = parser.parse_args()

    status = 0
    for entry, needs in ENTRIES:
        text = build(args.root, entry, needs)
        folder = args.output or os.path.join(args.root, DEFAULT_OUTPUT)
        status = max(status, check_or_write("amalgamate.py", os.path.join(folder, entry), text,
                                            args.root, args.check))
    return status

if __name__ == "__main__":
    sys.exit(main())
