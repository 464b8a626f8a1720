#!/usr/bin/env python3
"""Runs the commands of docs/getting-started.md as written and checks what they promise.

In the page, a fenced ```sh block right after a line `<!-- ci: run -->` is run (each line with
bash -e from the repository root, in order); a line `<!-- ci: expect PATH [PATH ...] -->`
lists files that the commands run so far must have written: each must exist, be non-empty and
be newer than the start of this check (so a file left by an earlier run does not count). A
`.pvd` file must also name at least one `.vtu` file, and each one it names must exist; a `.json`
file must parse. Used by .ci/run (phase "getting started"). Standard library only.

  tools/check_getting_started.py [--page docs/getting-started.md] [--dry-run]
"""

import argparse
import json
import os
import re
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN = re.compile(r"^<!--\s*ci:\s*run\s*-->\s*$")
EXPECT = re.compile(r"^<!--\s*ci:\s*expect\s+(.+?)\s*-->\s*$")


def steps(page):
    """[('run', [command lines]) | ('expect', [paths])] in page order."""
    with open(page, encoding="utf-8") as f:
        lines = f.read().splitlines()
    out, k = [], 0
    while k < len(lines):
        if RUN.match(lines[k]):
            k += 1
            if k >= len(lines) or not lines[k].startswith("```"):
                raise SystemExit("%s:%d: '<!-- ci: run -->' must be followed by a ``` block" % (page, k + 1))
            k += 1
            block = []
            while k < len(lines) and not lines[k].startswith("```"):
                if lines[k].strip():
                    block.append(lines[k])
                k += 1
            out.append(("run", block))
        else:
            m = EXPECT.match(lines[k])
            if m:
                out.append(("expect", m.group(1).split()))
        k += 1
    return out


def check_file(path, start):
    full = os.path.join(ROOT, path)
    if not os.path.isfile(full):
        return "missing"
    if os.path.getsize(full) == 0:
        return "empty"
    if os.path.getmtime(full) < start:
        return "not written by this run (older than the check)"
    if path.endswith(".pvd"):
        with open(full, encoding="utf-8") as f:
            files = re.findall(r'file="([^"]+)"', f.read())
        if not files:
            return "names no .vtu file"
        for name in files:
            if not os.path.isfile(os.path.join(os.path.dirname(full), name)):
                return "names %s, which does not exist" % name
    if path.endswith(".json"):
        try:
            with open(full, encoding="utf-8") as f:
                json.load(f)
        except ValueError as e:
            return "not JSON: %s" % e
    return None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--page", default=os.path.join(ROOT, "docs", "getting-started.md"))
    parser.add_argument("--dry-run", action="store_true", help="print the steps, run nothing")
    args = parser.parse_args()

    plan = steps(args.page)
    if not any(kind == "run" for kind, _ in plan):
        raise SystemExit("check_getting_started.py: no '<!-- ci: run -->' block in %s" % args.page)
    start = time.time() - 1  # file systems with coarse timestamps
    failures = 0
    for kind, items in plan:
        if kind == "run":
            for command in items:
                print("$ " + command, flush=True)
                if args.dry_run:
                    continue
                t0 = time.time()
                done = subprocess.run(["bash", "-e", "-c", command], cwd=ROOT)
                print("  (%.0f s, exit %d)" % (time.time() - t0, done.returncode), flush=True)
                if done.returncode != 0:
                    print("check_getting_started.py: the command failed")
                    return 1
        else:
            for path in items:
                if args.dry_run:
                    print("expect " + path)
                    continue
                why = check_file(path, start)
                print("  %s: %s" % (path, why or "ok"))
                failures += why is not None
    if failures:
        print("check_getting_started.py: %d promised file(s) wrong" % failures)
        return 1
    print("check_getting_started.py: every command ran and every promised file is there")
    return 0


if __name__ == "__main__":
    sys.exit(main())
