#!/usr/bin/env python3
"""Builds the single header single_include/coneflow/coneflow.hpp from include/.

Starting at include/coneflow/coneflow.hpp, every `#include "coneflow/..."` (or <coneflow/...>)
is replaced by the text of that header, depth first, each header once (a later include of an
already inlined header is dropped). `#pragma once` of inlined headers is removed; the result
has one of its own. System includes (<Eigen/Core>, <vector>, ...) stay as they are. The output
is deterministic (no dates, no absolute paths), so CI can regenerate it and compare.

Standard library only; runs with any python3.

  tools/amalgamate.py                 write single_include/coneflow/coneflow.hpp
  tools/amalgamate.py --output F      write F instead
  tools/amalgamate.py --check         exit 1 (and show a short diff) if the file is stale
"""

import argparse
import os
import re
import sys

from generated_file import check_or_write, repo_root

INCLUDE = re.compile(r'^\s*#\s*include\s*(?:"(coneflow/[^"]+)"|<(coneflow/[^>]+)>)')
PRAGMA_ONCE = re.compile(r"^\s*#\s*pragma\s+once\b")
IF_OPEN = re.compile(r"^\s*#\s*if(n?def)?\b")
IF_CLOSE = re.compile(r"^\s*#\s*endif\b")
VERSION = re.compile(r"project\s*\(\s*coneflow\s+VERSION\s+([0-9.]+)", re.IGNORECASE)
DEFAULT_OUTPUT = os.path.join("single_include", "coneflow", "coneflow.hpp")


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
        self.out.append("// ---- begin %s ----" % rel)
        depth = 0
        for number, line in enumerate(lines, 1):
            if PRAGMA_ONCE.match(line):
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
        self.out.append("// ---- end %s ----" % rel)


def build(root):
    include_dir = os.path.join(root, "include")
    umbrella = "coneflow/coneflow.hpp"
    if not os.path.isfile(os.path.join(include_dir, "coneflow", "coneflow.hpp")):
        raise SystemExit("amalgamate.py: include/coneflow/coneflow.hpp does not exist "
                         "(run tools/update_umbrella.py)")
    amalgamator = Amalgamator(include_dir)
    amalgamator.done.add(umbrella)
    amalgamator.emit_file(umbrella)
    banner = [
        "// coneflow %s: single-header distribution." % project_version(root),
        "//",
        "// GENERATED FILE, DO NOT EDIT. Made by tools/amalgamate.py from include/coneflow/",
        "// coneflow.hpp and the %d headers it reaches; edit those and rerun the script."
        % (len(amalgamator.done) - 1),
        "// Needs Eigen 3.4 (and CGAL 5.5 for the mesh/pfem parts) on the include path.",
        "// The opt-in backends (coneflow/backends/*.hpp) are not part of it.",
        "#pragma once",
        "",
    ]
    return "\n".join(banner + amalgamator.out) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=repo_root(), help="repository root")
    parser.add_argument("--output", help="output path (default %s)" % DEFAULT_OUTPUT)
    parser.add_argument("--check", action="store_true",
                        help="do not write; exit 1 if the checked-in single header is stale")
    args = parser.parse_args()

    text = build(args.root)
    target = args.output or os.path.join(args.root, DEFAULT_OUTPUT)
    return check_or_write("amalgamate.py", target, text, args.root, args.check)

if __name__ == "__main__":
    sys.exit(main())
