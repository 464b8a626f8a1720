#!/usr/bin/env python3
"""Checks the links of the repository's Markdown (README.md, docs/, examples/, ...).

Every Markdown link or image ([text](target), ![alt](target), <http://...>, and bare URLs) must
point inside the repository: a relative path to a file or folder that exists (an #anchor after it
is allowed). Refused: URLs (http:, https:, ftp:, file:, mailto:), absolute paths, and relative
paths that leave the repository. Text in code spans and fenced code blocks is not checked (commands
and code are not links). Standard library only.

  tools/check_docs_links.py          exit 1 listing every bad link (file:line: target: why)
"""

import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SKIP_DIRS = {".git", "build", "single_include"}
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
AUTOLINK = re.compile(r"<((?:https?|ftp|file|mailto):[^>\s]+)>")
BARE_URL = re.compile(r"(?<![\w/(<])((?:https?|ftp)://[^\s)>\]]+)")
REFERENCE = re.compile(r"^\s*\[[^\]]+\]:\s*(\S+)")


def markdown_files():
    for dirpath, dirnames, filenames in os.walk(ROOT):
        dirnames[:] = sorted(d for d in dirnames
                             if d not in SKIP_DIRS and not d.startswith("build"))
        for name in sorted(filenames):
            if name.endswith(".md"):
                yield os.path.join(dirpath, name)


def strip_code(line):
    return re.sub(r"`[^`]*`", "", line)


def problems(path):
    folder = os.path.dirname(path)
    fenced = False
    with open(path, encoding="utf-8") as f:
        for number, raw in enumerate(f, 1):
            if raw.lstrip().startswith("```") or raw.lstrip().startswith("~~~"):
                fenced = not fenced
                continue
            if fenced:
                continue
            line = strip_code(raw)
            targets = [m.group(1) for m in LINK.finditer(line)]
            targets += [m.group(1) for m in AUTOLINK.finditer(line)]
            targets += [m.group(1) for m in REFERENCE.finditer(line)]
            for m in BARE_URL.finditer(LINK.sub("", line)):
                targets.append(m.group(1))
            for target in targets:
                why = check(folder, target)
                if why:
                    yield number, target, why


def check(folder, target):
    if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target):
        return "a link outside the repository (URL)"
    if target.startswith("#"):
        return None
    path = target.split("#", 1)[0]
    if path.startswith("/"):
        return "an absolute path"
    full = os.path.normpath(os.path.join(folder, path))
    if os.path.relpath(full, ROOT).startswith(".."):
        return "leaves the repository"
    if not os.path.exists(full):
        return "no such file in the repository"
    return None


def main():
    bad = 0
    files = 0
    for path in markdown_files():
        files += 1
        for number, target, why in problems(path):
            bad += 1
            print("%s:%d: %s: %s" % (os.path.relpath(path, ROOT), number, target, why))
    if bad:
        print("check_docs_links.py: %d bad link(s) in %d Markdown files" % (bad, files))
        return 1
    print("check_docs_links.py: every link of %d Markdown files stays in the repository" % files)
    return 0


if __name__ == "__main__":
    sys.exit(main())
