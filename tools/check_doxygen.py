#!/usr/bin/env python3
"""Builds the API reference with Doxygen (docs/Doxyfile) and checks its warnings.

Any documentation error (a bad command, an unknown HTML tag, an undocumented parameter) fails.
Undocumented members fail unless listed in docs/doxygen_undocumented.txt, the list of members
that were undocumented when the check came in (file and member, no line numbers, so edits
elsewhere do not disturb it): the list may only shrink. A listed member that is now documented
is reported so that its line can be deleted (--update rewrites the list from the current run).

  tools/check_doxygen.py [--doxygen doxygen] [--update]
"""

import argparse
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LOG = os.path.join(ROOT, "build", "doxygen", "warnings.log")
BASELINE = os.path.join(ROOT, "docs", "doxygen_undocumented.txt")
WARNING = re.compile(r"^(?P<file>[^:]+):(?P<line>\d+): warning: (?P<text>.*)$")
UNDOC = re.compile(r"^Member (?P<member>.+?) \((?P<kind>[\w ]+)\) of (?P<scope>.+) is not documented\.$")


def run_doxygen(doxygen):
    os.makedirs(os.path.dirname(LOG), exist_ok=True)
    if os.path.exists(LOG):
        os.remove(LOG)
    done = subprocess.run([doxygen, "docs/Doxyfile"], cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        print(done.stdout + done.stderr)
        raise SystemExit("check_doxygen.py: doxygen failed (exit %d)" % done.returncode)
    with open(LOG, encoding="utf-8", errors="replace") as f:
        return f.read().splitlines()


def classify(lines):
    undocumented, errors = set(), []
    for k, line in enumerate(lines):
        m = WARNING.match(line)
        if not m:
            continue
        rel = os.path.relpath(m.group("file"), ROOT)
        u = UNDOC.match(m.group("text"))
        if u:
            undocumented.add("%s: %s (%s) of %s" % (rel, u.group("member"), u.group("kind"),
                                                    u.group("scope")))
        else:
            detail = m.group("text")
            if k + 1 < len(lines) and lines[k + 1].startswith("  "):
                detail += " " + lines[k + 1].strip()
            errors.append("%s:%s: %s" % (rel, m.group("line"), detail))
    return undocumented, errors


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--doxygen", default="doxygen")
    parser.add_argument("--update", action="store_true")
    args = parser.parse_args()

    undocumented, errors = classify(run_doxygen(args.doxygen))
    if args.update:
        with open(BASELINE, "w", encoding="utf-8") as f:
            f.write("# Public members without a Doxygen comment, when tools/check_doxygen.py came in.\n"
                    "# This list may only shrink: document a member, then delete its line.\n")
            f.write("".join(line + "\n" for line in sorted(undocumented)))
        print("check_doxygen.py: wrote %d members to %s" % (len(undocumented),
                                                            os.path.relpath(BASELINE, ROOT)))
        return 0
    baseline = set()
    if os.path.exists(BASELINE):
        with open(BASELINE, encoding="utf-8") as f:
            baseline = {l.rstrip("\n") for l in f if l.strip() and not l.startswith("#")}
    new = sorted(undocumented - baseline)
    fixed = sorted(baseline - undocumented)
    for e in errors:
        print("doc error: " + e)
    for n in new:
        print("undocumented (new): " + n)
    for f_ in fixed:
        print("now documented, delete from docs/doxygen_undocumented.txt: " + f_)
    print("check_doxygen.py: %d documentation errors, %d new undocumented members, %d listed "
          "(build/doxygen/html/index.html)" % (len(errors), len(new), len(undocumented & baseline)))
    return 1 if errors or new else 0


if __name__ == "__main__":
    sys.exit(main())
