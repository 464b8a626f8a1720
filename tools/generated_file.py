"""What tools/amalgamate.py and tools/update_umbrella.py share: the repository root, atomic writes
and the --check comparison of a generated file with the checked-in one."""

import difflib
import os
import sys
import tempfile


def repo_root():
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def write_atomic(path, text):
    """Writes text to path via a temporary file in the same folder and a rename, so a reader
    (or a build) never sees half a header."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=".hpp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as out:
            out.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_or_empty(path):
    if not os.path.exists(path):
        return ""
    with open(path, encoding="utf-8") as f:
        return f.read()


def check_or_write(tool, target, text, root, check, max_diff_lines=60):
    """With check: returns 0 if target holds text, else prints (the start of) a diff, says how to
    regenerate and returns 1. Without: writes text to target atomically and returns 0."""
    rel = os.path.relpath(target, root)
    if not check:
        write_atomic(target, text)
        return 0
    existing = read_or_empty(target)
    if existing == text:
        print("%s: %s is up to date" % (tool, rel))
        return 0
    diff = list(difflib.unified_diff(existing.splitlines(True), text.splitlines(True),
                                     "checked in", "regenerated", n=1))
    sys.stdout.writelines(diff[:max_diff_lines])
    if len(diff) > max_diff_lines:
        print("... (%d more diff lines)" % (len(diff) - max_diff_lines))
    sys.stderr.write("%s: %s is stale: run python3 tools/update_umbrella.py && "
                     "python3 tools/amalgamate.py, then commit both\n" % (tool, rel))
    return 1
