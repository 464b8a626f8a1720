#!/usr/bin/python3
"""Kill-and-resume check of a PFEM run (CTest `pfem_kill_and_resume`).

Runs examples/column_collapse (a small column, a checkpoint and a VTU every step) once without
interruption, then again killed with SIGKILL at a random moment after a random step, then resumed
from what the killed run left (--resume). Every output of the resumed run must equal the
uninterrupted run's bit for bit: each VTU file and the PVD series byte for byte, history.csv and
summary.json field by field except the measured seconds. No temporary file may be left over.

Both runs use the same thread count (OMP_NUM_THREADS, 2 unless set): the step is bit for bit
repeatable at a fixed thread count (the condensed solver sums every entry's terms in block order),
not across thread counts (the supernodal factor splits its work by the thread count).

usage: kill_and_resume.py COLUMN_COLLAPSE WORK_DIR [--seed N] [--steps N]
"""

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time


def run_args(exe, out, steps):
    return [exe, "--elements", "96", "--steps", str(steps), "--checkpoint-every", "1",
            "--output-every", "1", "--out", out, "--quiet"]


def history_rows(path):
    try:
        with open(path) as f:
            return max(0, sum(1 for _ in f) - 1)
    except OSError:
        return 0


def physics_of_history(path):
    """history.csv without its measured-seconds columns (every *_s column but time_s and dt_s)."""
    with open(path) as f:
        lines = f.read().splitlines()
    header = lines[0].split(",")
    keep = [i for i, name in enumerate(header)
            if not (name.endswith("_s") and name not in ("time_s", "dt_s"))]
    return [[row.split(",")[i] for i in keep] for row in lines]


def physics_of_summary(path):
    with open(path) as f:
        summary = json.load(f)
    for key in ("solve_s", "remesh_s", "map_s"):
        summary.pop(key, None)
    return summary


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("exe")
    parser.add_argument("work")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--steps", type=int, default=10)
    a = parser.parse_args()
    seed = a.seed if a.seed is not None else int(time.time() * 1000) % 100000
    rng = random.Random(seed)
    kill_after = rng.randint(1, a.steps - 3)   # steps completed before the kill
    extra_delay = rng.uniform(0.0, 0.9)         # fraction of a step's time after that
    print(f"seed {seed}: kill after step {kill_after} + {extra_delay:.2f} of a step")

    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "2")
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    shutil.rmtree(a.work, ignore_errors=True)
    whole, split = os.path.join(a.work, "whole"), os.path.join(a.work, "split")

    start = time.monotonic()
    subprocess.run(run_args(a.exe, whole, a.steps), check=True, env=env)
    per_step = (time.monotonic() - start) / a.steps

    child = subprocess.Popen(run_args(a.exe, split, a.steps), env=env)
    history = os.path.join(split, "history.csv")
    while history_rows(history) < kill_after and child.poll() is None:
        time.sleep(0.005)
    time.sleep(extra_delay * per_step)
    if child.poll() is not None:
        print(f"the run finished before the kill (exit {child.returncode}): nothing to test")
        return 1
    child.send_signal(signal.SIGKILL)
    child.wait()
    rows_at_kill = history_rows(history)
    print(f"killed with {rows_at_kill} steps in history.csv")

    resumed = subprocess.run(run_args(a.exe, split, a.steps) + ["--resume"], env=env)
    if resumed.returncode != 0:
        print(f"the resumed run failed with exit code {resumed.returncode}")
        return 1

    failures = []
    whole_files = sorted(f for f in os.listdir(whole))
    split_files = sorted(f for f in os.listdir(split))
    if whole_files != split_files:
        failures.append(f"files differ: {set(whole_files) ^ set(split_files)}")
    for name in whole_files:
        if name.endswith(".vtu") or name.endswith(".pvd"):
            with open(os.path.join(whole, name), "rb") as f1, open(os.path.join(split, name), "rb") as f2:
                if f1.read() != f2.read():
                    failures.append(f"{name} differs")
    if physics_of_history(os.path.join(whole, "history.csv")) != \
            physics_of_history(os.path.join(split, "history.csv")):
        failures.append("history.csv differs (outside the seconds columns)")
    if physics_of_summary(os.path.join(whole, "summary.json")) != \
            physics_of_summary(os.path.join(split, "summary.json")):
        failures.append("summary.json differs (outside the seconds)")
    leftovers = [f for f in split_files if ".tmp" in f]
    if leftovers:
        failures.append(f"temporary files left: {leftovers}")
    vtus = sum(1 for f in whole_files if f.endswith(".vtu"))
    if vtus != a.steps + 1:
        failures.append(f"{vtus} VTU files, expected {a.steps + 1}")
    for failure in failures:
        print("FAILED:", failure)
    if not failures:
        print(f"resumed run equals the uninterrupted one: {vtus} VTU files, history, summary")
        shutil.rmtree(a.work, ignore_errors=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
