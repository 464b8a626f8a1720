#!/usr/bin/env python3
"""Checks that the CGAL-free entry headers compile on a machine without CGAL.

CGAL sits in /usr/include with the C library, so it cannot be left off the include path by
flags alone. This script builds a stand-in system include folder: a folder of symbolic links to
every entry of each system include directory of the compiler except CGAL/ (and the Boost and
GMP/MPFR headers CGAL needs, so nothing of CGAL's stack is reachable), then compiles with
-nostdinc and only that folder, Eigen and coneflow's include/ on the path:

  - coneflow/solver.hpp and coneflow/fem.hpp (include/ and single_include/) must compile;
  - coneflow/coneflow.hpp must FAIL with a missing CGAL header (the control: it shows that the
    stand-in really hides CGAL, so a passing entry proves something).

Each program includes the entry header only and uses a little of it; -fsyntax-only, since
the question is which headers are reached (CGAL is included at the top of the headers that
need it, never inside a template), and instantiating the solver would take minutes. Standard library only.

  tools/check_no_cgal.py [--cxx g++] [--eigen /usr/include/eigen3]
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile

HIDDEN = {"CGAL", "boost", "gmp.h", "gmpxx.h", "mpfr.h", "mpf2mpfr.h", "eigen3"}

SOLVER_PROGRAM = r"""
#include <coneflow/solver.hpp>
int main() {
  coneflow::ConicProblem p;
  p.cones = {coneflow::nonnegative_cone(1)};
  coneflow::Settings settings;
  return p.cones.size() == 1 && settings.max_iterations > 0 ? 0 : 1;
}
"""

FEM_PROGRAM = r"""
#include <coneflow/fem.hpp>
int main() {
  using namespace coneflow;
  TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 1, 1, 1);
  return mesh.num_tetrahedra() > 0 ? 0 : 1;
}
"""

UMBRELLA_PROGRAM = "#include <coneflow/coneflow.hpp>\nint main() { return 0; }\n"


def system_dirs(cxx):
    out = subprocess.run([cxx, "-xc++", "-E", "-v", os.devnull], capture_output=True, text=True)
    text = out.stderr
    start = text.find("#include <...> search starts here:")
    end = text.find("End of search list.")
    if start < 0 or end < 0:
        raise SystemExit("check_no_cgal.py: cannot read the include search list of %s" % cxx)
    return [line.strip() for line in text[start:end].splitlines()[1:] if line.strip()]


def stand_in(dirs, folder):
    """One folder per system include dir, linking all but HIDDEN; returns the -isystem flags."""
    flags = []
    for k, d in enumerate(dirs):
        if not os.path.isdir(d):
            continue
        target = os.path.join(folder, "sys%d" % k)
        os.makedirs(target)
        for name in os.listdir(d):
            if name in HIDDEN:
                continue
            os.symlink(os.path.join(d, name), os.path.join(target, name))
        flags += ["-isystem", target]
    return flags


def compile_program(cxx, flags, source, folder, name):
    path = os.path.join(folder, name + ".cpp")
    with open(path, "w", encoding="utf-8") as f:
        f.write(source)
    cmd = [cxx, "-std=c++17", "-nostdinc", "-fsyntax-only"] + flags + [path]
    run = subprocess.run(cmd, capture_output=True, text=True)
    return run.returncode, run.stderr


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cxx", default="g++")
    parser.add_argument("--eigen", default="/usr/include/eigen3")
    parser.add_argument("--root", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    args = parser.parse_args()
    cxx = shutil.which(args.cxx) or args.cxx

    failures = 0
    folder = tempfile.mkdtemp(prefix="coneflow-no-cgal-")
    try:
        base = stand_in(system_dirs(cxx), folder) + ["-isystem", args.eigen]
        # The stand-in must itself be a working system folder: the standard library compiles.
        rc, err = compile_program(cxx, base, "#include <vector>\n#include <cmath>\nint main(){}\n",
                                  folder, "stdlib")
        if rc != 0:
            print(err)
            raise SystemExit("check_no_cgal.py: the stand-in include folder is broken")
        for tree in ("include", "single_include"):
            flags = base + ["-I", os.path.join(args.root, tree)]
            for name, source in (("solver", SOLVER_PROGRAM), ("fem", FEM_PROGRAM)):
                rc, err = compile_program(cxx, flags, source, folder, name)
                ok = rc == 0
                print("%-15s %-8s without CGAL: %s" % (tree, name + ".hpp",
                                                        "compiles" if ok else "FAILS"))
                if not ok:
                    failures += 1
                    print(err[:4000])
            rc, err = compile_program(cxx, flags, UMBRELLA_PROGRAM, folder, "umbrella")
            hidden = rc != 0 and re.search(r"CGAL/[^ ]*: No such file", err) is not None
            print("%-15s %-8s without CGAL: %s" % (
                tree, "coneflow.hpp",
                "fails on a missing CGAL header, as it must" if hidden else "DID NOT FAIL ON CGAL"))
            if not hidden:
                failures += 1
                print(err[:4000])
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    if failures:
        print("check_no_cgal.py: %d check(s) failed" % failures)
        return 1
    print("check_no_cgal.py: solver.hpp and fem.hpp need no CGAL")
    return 0


if __name__ == "__main__":
    sys.exit(main())
