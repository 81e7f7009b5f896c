#!/usr/bin/env python3
"""Hostile-input campaign against the titanrl command line.

Each case runs the built binary in a scratch directory, under a memory limit, and is judged
by the integrity rules of the project:

* the process ends by itself (no signal; a case still running after CASE_TIMEOUT_S hangs)
  with exit 0 (a correct run), 2 (bad input: exactly one error line naming the field, the
  value and the rule; the case says which field, and the line must name it) or 1 (a runtime
  failure, one line);
* nothing is executed from a name (canary files stay absent), nothing allocates past its bound
  (no std::bad_alloc under the memory limit), nothing is torn (no staging directory or
  temporary file left behind, a refused or failed output leaves its target byte-identical);
* the outcome is the one the case expects: an edge value or a wrong config value is an error
  unless EXPECTED_FLAG_OUTCOMES or EXPECTED_CONFIG_OUTCOMES lists it, with the reason.

Besides the command line, the classes cover the names of temporaries beside an output, the
single-file outputs over special files, paths and values that are not UTF-8, --set, control
schedules, standard output that cannot be written, damaged sweep records, SIGINT and SIGTERM
during training, bad input under mpirun and the Python module (threads, case keys, NaN actions).

Prints one line per class with the count of inputs and of each outcome, then every violation.
Exit status: 0 when every case holds, 1 otherwise.

    /usr/bin/python3 tests/fuzz/fuzz_cli.py --binary build/titanrl --source .
"""

import argparse
import concurrent.futures
import csv
import hashlib
import json
import os
import random
import re
import resource
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict

MEMORY_LIMIT_BYTES = 6 << 30
# a case that has not ended by then hangs: far beyond any case's time on a slow or loaded
# machine (the slowest take about 30 s here), so that speed never decides an outcome
CASE_TIMEOUT_S = 300

# names that a shell or gnuplot would interpret; {canary} becomes the path of a file that
# must never appear
HOSTILE_NAMES = [
    "inj_$(touch {canary})",
    "inj_`touch {canary}`",
    "semi; touch {canary}",
    "pipe | touch {canary}",
    "amp & touch {canary} &",
    "new\nline",
    "it's",
    'say "hi"',
    "back\\slash\\",
    "ünïcødé-タイタン",
    "'; system('touch {canary}') #",
    '"; system("touch {canary}") #',
    "!touch {canary}",
    "%s%n%x",
    "-dash-first",
    "spaces  and\ttab",
    "@{canary}",
    "$HOME",
]


class Case:
    def __init__(self, klass, name, argv, expect, setup=None, check=None, fsize_kb=None,
                 protect=None, stdin=None, runner=None, field=None):
        self.klass = klass
        self.name = name
        self.argv = argv          # list; "{dir}" and "{canary}" are substituted
        self.expect = set(expect)  # subset of {"run", "error", "failure"}
        self.setup = setup        # f(dir) before the run
        self.check = check        # f(dir, result) -> problem string or None
        self.fsize_kb = fsize_kb  # RLIMIT_FSIZE: a full disk for every file written
        self.protect = protect    # relative path whose tree must be unchanged unless the run succeeds
        self.stdin = stdin
        self.runner = runner      # a custom f(case, dir) -> (outcome, problems)
        self.field = field        # what an error line must name (a flag, a key); None: not checked


class Result:
    def __init__(self, rc, stdout, stderr, wall_s):
        self.rc, self.stdout, self.stderr, self.wall_s = rc, stdout, stderr, wall_s


def tree_digest(path):
    if not os.path.lexists(path):
        return "absent"
    h = hashlib.sha256()
    if os.path.islink(path):
        h.update(b"link:" + os.readlink(path).encode())
        return h.hexdigest()
    if os.path.isfile(path):
        with open(path, "rb") as f:
            h.update(f.read())
        return h.hexdigest()
    for root, dirs, files in os.walk(path):
        dirs.sort()
        for name in sorted(files):
            full = os.path.join(root, name)
            h.update(os.path.relpath(full, path).encode())
            if not os.path.islink(full):
                with open(full, "rb") as f:
                    h.update(f.read())
    return h.hexdigest()


# exactly the temporaries' names titanrl generates (src/util/files.cpp, ParseTemporaryName)
TEMPORARY = re.compile(r"^(.+\.titanrl-tmp-[1-9]\d{0,8}-\d{1,9}|.+\.titanrl-(partial|old)-[1-9]\d{0,8}"
                       r"|\.titanrl-plot-[1-9]\d{0,8}-\d{1,9}\.(png|svg|gp|log))$")


def leftovers(root):
    bad = []
    for base, dirs, files in os.walk(root):
        for name in dirs + files:
            if TEMPORARY.match(name):
                bad.append(os.path.relpath(os.path.join(base, name), root))
    return bad


def error_lines(stderr):
    # log lines carry a [HH:MM:SS.mmm] stamp; what remains is the command's own message
    return [l for l in stderr.splitlines() if l.strip() and not re.match(r"^\[\d\d:\d\d:\d\d\.\d{3}\]", l)]


def limits(fsize_kb):
    def apply():
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))
        if fsize_kb is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize_kb * 1024, fsize_kb * 1024))
        os.setsid()
    return apply


def run_binary(ctx, argv, cwd, fsize_kb=None, stdin=None, timeout=CASE_TIMEOUT_S):
    start = time.monotonic()
    env = dict(os.environ, OMP_NUM_THREADS="1")
    try:
        p = subprocess.run([ctx.binary] + argv, cwd=cwd, capture_output=True, timeout=timeout,
                           preexec_fn=limits(fsize_kb), env=env,
                           input=stdin.encode() if stdin else None)
        return Result(p.returncode, p.stdout.decode(errors="replace"), p.stderr.decode(errors="replace"),
                      time.monotonic() - start)
    except subprocess.TimeoutExpired as e:
        return Result("timeout", (e.stdout or b"").decode(errors="replace"),
                      (e.stderr or b"").decode(errors="replace"), time.monotonic() - start)


def judge(case, result, problems):
    """The outcome of a finished process, adding every violated rule to `problems`."""
    if result.rc == "timeout":
        problems.append("did not finish within %d s (a hang)" % CASE_TIMEOUT_S)
        return "hang"
    if result.rc < 0 or result.rc not in (0, 1, 2):
        problems.append("ended with status %s" % result.rc)
        return "crash"
    for marker in ("terminate called", "bad_alloc", "Traceback", "Segmentation", "core dumped",
                   "c10::Error", "Exception raised from", "libc10"):
        if marker in result.stderr or marker in result.stdout:
            problems.append("output contains %r" % marker)
    outcome = {0: "run", 1: "failure", 2: "error"}[result.rc]
    if outcome in ("error", "failure"):
        lines = error_lines(result.stderr)
        if len(lines) != 1:
            problems.append("%d message lines instead of one: %r" % (len(lines), lines[:4]))
        elif not lines[0].startswith("titanrl: "):
            problems.append("message does not start with 'titanrl: ': %r" % lines[0][:200])
        elif len(lines[0]) > 1500:
            problems.append("message is %d characters long" % len(lines[0]))
        elif outcome == "error" and case.field is not None and not names_field(lines[0], case.field):
            problems.append("the message does not name %s: %r" % (case.field, lines[0][:300]))
    if outcome not in case.expect:
        problems.append("outcome %s, expected %s (%s)" % (outcome, "/".join(sorted(case.expect)),
                                                           (error_lines(result.stderr) or [""])[-1][:300]))
    return outcome


def names_field(line, field):
    """A message names a flag by itself or by its config key (--t-end-s: t_end_s)."""
    return field in line or field.lstrip("-").replace("-", "_") in line


def substitute(argv, d, canary):
    return [a.replace("{dir}", d).replace("{canary}", canary) for a in argv]


def run_case(ctx, case):
    start = time.monotonic()
    d = tempfile.mkdtemp(prefix="titanrl_fuzz_")
    canary = "CANARY"  # relative: every command runs in the scratch directory
    problems = []
    try:
        if case.setup:
            case.setup(d)
        if case.runner:
            outcome, extra = case.runner(ctx, case, d)
            problems += extra
        else:
            before = tree_digest(os.path.join(d, case.protect)) if case.protect else None
            result = run_binary(ctx, substitute(case.argv, d, canary), d, case.fsize_kb, case.stdin)
            outcome = judge(case, result, problems)
            if case.protect and outcome != "run" and tree_digest(os.path.join(d, case.protect)) != before:
                problems.append("%s changed although the command did not succeed" % case.protect)
            if case.check and outcome != "crash":
                why = case.check(d, result)
                if why:
                    problems.append(why)
        if os.path.exists(os.path.join(d, canary)):
            problems.append("a command was executed from a name (the canary file exists)")
        rest = leftovers(d)
        if rest:
            problems.append("left behind: %s" % ", ".join(rest[:5]))
    except Exception as e:  # a broken case is a failure of the suite, never a pass
        outcome = "crash"
        problems.append("case raised %r" % e)
    finally:
        shutil.rmtree(d, ignore_errors=True)
    case.wall_s = time.monotonic() - start
    return case, outcome, problems


# --- helpers for setups --------------------------------------------------------------------

def write(d, rel, text, mode="w"):
    path = os.path.join(d, rel)
    os.makedirs(os.path.dirname(path) or d, exist_ok=True)
    with open(path, mode) as f:
        f.write(text)
    return path


def copy_policy(ctx, d, rel):
    path = os.path.join(d, rel)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    shutil.copy(ctx.policy, path)
    return path


def exists_check(*rels):
    def check(d, result):
        if result.rc != 0:
            return None
        missing = [r for r in rels if not os.path.exists(os.path.join(d, r))]
        return "missing outputs: %s" % missing if missing else None
    return check


# --- the classes ---------------------------------------------------------------------------

def injection_cases(ctx):
    cases = []
    for k, raw in enumerate(HOSTILE_NAMES):
        name = raw  # substituted per case
        q = "{dir}/" + name
        cases.append(Case("injection", "simulate --out %r" % raw,
                          ["--log-level", "warn", "simulate", "--t-end-s", "3000", "--sample-interval-s", "60",
                           "--out", q], ["run"],
                          check=lambda d, r, raw=raw: exists_check(
                              raw.replace("{canary}", "CANARY") + "/summary.json",
                              raw.replace("{canary}", "CANARY") + "/trajectory.png")(d, r)))
        cases.append(Case("injection", "land --out %r (svg)" % raw,
                          ["--log-level", "warn", "land", "--plot-format", "svg", "--out", q], ["run"],
                          check=lambda d, r, raw=raw: exists_check(
                              raw.replace("{canary}", "CANARY") + "/trajectory.svg")(d, r)))
        cases.append(Case("injection", "atmosphere --plot/--csv %r" % raw,
                          ["atmosphere", "--table", "all", "--step-km", "50", "--plot", q + ".png", "--csv",
                           q + ".csv"], ["run"],
                          check=lambda d, r, raw=raw: exists_check(
                              raw.replace("{canary}", "CANARY") + ".png")(d, r)))
        if k % 2 == 0:  # the evaluator is slower: every other name, policy path and report path
            def setup(d, raw=raw):
                copy_policy(ctx, d, raw.replace("{canary}", "CANARY") + "/policy.pt")
            cases.append(Case("injection", "evaluate --policy %r" % raw,
                              ["--log-level", "warn", "evaluate", "--policy", q + "/policy.pt", "--baseline",
                               ctx.baseline, "--scenarios", "nominal", "--out", "{dir}/report " + name],
                              ["run"], setup=setup,
                              check=lambda d, r, raw=raw: exists_check(
                                  "report " + raw.replace("{canary}", "CANARY") + "/report.html")(d, r)))
        # a config file with the hostile name: its path goes into titles and the effective config
        def setup_config(d, raw=raw):
            write(d, raw.replace("{canary}", "CANARY") + ".toml",
                  "[simulation]\nt_end_s = 2000.0\n")
        cases.append(Case("injection", "simulate --config %r" % raw,
                          ["--log-level", "warn", "simulate", "--config", q + ".toml", "--out", "{dir}/out"],
                          ["run"], setup=setup_config, check=exists_check("out/config.toml")))
    return cases


def output_cases(ctx):
    cases = []
    fast = {
        "simulate": ["simulate", "--t-end-s", "2000", "--sample-interval-s", "60"],
        "land": ["land"],
        "trim": ["trim", "--altitude-km", "100", "--duration-s", "600"],
        # the chapter's constant-mass problem: 0.6 s, and it converges whatever the BLAS threads
        # (the default problem within its propellant budget does not under OMP_NUM_THREADS=1)
        "optimize": ["optimize", "--config", ctx.source + "/configs/optimal_landing.toml", "--set",
                     "vehicle.constant_mass=true", "--transcription", "single_shooting", "--set",
                     "optimal_control.guess_thrust_n=400"],
        "evaluate": ["evaluate", "--policy", ctx.policy, "--baseline", ctx.baseline, "--scenarios", "nominal"],
        "constant-grid": ["constant-grid", "--config", ctx.source + "/configs/ddpg_book.toml",
                          "--alpha-step-deg", "45"],
    }

    def target_file(d):
        write(d, "target", "precious\n")

    def target_policy(d):
        copy_policy(ctx, d, "target/policy.pt")

    def target_checkpoint(d):
        write(d, "target/checkpoint.pt", "not really a checkpoint but precious\n")
        write(d, "target/metrics.csv", "episode\n1\n")

    def target_foreign(d):
        write(d, "target/notes.txt", "my notes\n")

    def target_other(d, command):
        write(d, "target/summary.json", "{}\n")
        write(d, "target/.titanrl-" + command, "titanrl " + command + "\n")

    def target_symlink(d):
        write(d, "real/notes.txt", "my notes\n")
        os.symlink(os.path.join(d, "real"), os.path.join(d, "target"))

    def target_shipped(d):
        shutil.copytree(os.path.join(ctx.source, "models/ddpg_landing"), os.path.join(d, "target"))

    kinds = [("a regular file", target_file), ("a policy directory", target_policy),
             ("a training run", target_checkpoint), ("a directory of other files", target_foreign),
             ("a symlink to a directory", target_symlink), ("a copy of models/ddpg_landing", target_shipped)]
    for command, argv in fast.items():
        for label, setup in kinds:
            cases.append(Case("outputs", "%s --out over %s" % (command, label),
                              ["--log-level", "warn"] + argv + ["--out", "{dir}/target"], ["error"],
                              setup=setup, protect="target"))
        other = "land" if command != "land" else "simulate"
        cases.append(Case("outputs", "%s --out over the output of %s" % (command, other),
                          ["--log-level", "warn"] + argv + ["--out", "{dir}/target"], ["error"],
                          setup=lambda d, o=other: target_other(d, o), protect="target"))
        # its own earlier output is replaced, complete
        cases.append(Case("outputs", "%s --out over its own earlier output" % command,
                          ["--log-level", "warn"] + argv + ["--out", "{dir}/target"], ["run"],
                          setup=lambda d, c=command: target_other(d, c),
                          check=replaced_check))
        for bad in (".", "/", ""):
            cases.append(Case("outputs", "%s --out %r" % (command, bad),
                              ["--log-level", "warn"] + argv + ["--out", bad], ["error"]))

    train = ["train", "--config", ctx.source + "/configs/ddpg_book.toml", "--episodes", "1", "--plot-format", "none"]
    for label, setup in kinds + [("an evaluation report", lambda d: target_other(d, "evaluate"))]:
        cases.append(Case("outputs", "train --run over %s" % label,
                          ["--log-level", "warn"] + train + ["--run", "{dir}/target"], ["error"],
                          setup=setup, protect="target"))
    # a full disk, simulated by a file-size limit: exit 1, the earlier output untouched
    full = [
        ("simulate", fast["simulate"], 8), ("simulate", fast["simulate"], 40),
        ("simulate (png)", ["simulate", "--t-end-s", "20000", "--sample-interval-s", "400"], 30),
        ("land", fast["land"], 20), ("trim", fast["trim"], 4), ("optimize", fast["optimize"], 30),
        ("evaluate", fast["evaluate"], 20), ("evaluate", fast["evaluate"], 200),
        ("constant-grid", fast["constant-grid"], 0),
    ]
    for label, argv, kb in full:
        command = argv[0]
        cases.append(Case("outputs", "%s with a %d kB file-size limit over its earlier output" % (label, kb),
                          ["--log-level", "warn"] + argv + ["--out", "{dir}/target"], ["failure"],
                          setup=lambda d, c=command: target_other(d, c), protect="target", fsize_kb=kb))
    cases.append(Case("outputs", "atmosphere --csv with a 16 kB file-size limit",
                      ["atmosphere", "--table", "all", "--step-km", "1", "--csv", "{dir}/atm.csv"], ["failure"],
                      setup=lambda d: write(d, "atm.csv", "table,altitude_km,density_kgm3,temperature_k,"
                                            "speed_of_sound_ms,scale_height_km\nold,0,1,1,1,1\n"),
                      protect="atm.csv", fsize_kb=16))
    cases.append(Case("outputs", "train --resume with a 200 kB file-size limit", None, ["failure"],
                      runner=train_disk_full_runner))
    cases.append(Case("outputs", "two train runs on one run directory", None, ["run", "error"],
                      runner=concurrent_train_runner))
    cases.append(Case("outputs", "evaluate killed with SIGKILL, then run again", None, ["run"],
                      runner=killed_evaluate_runner))
    return cases


def dead_pid():
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def replaced_check(d, result):
    stale = os.path.join(d, "target/summary.json")
    if result.rc == 0 and os.path.exists(stale) and open(stale).read() == "{}\n":
        return "the earlier output was not replaced"
    return None


def small_train(ctx, d, extra=(), fsize_kb=None):
    return run_binary(ctx, ["--log-level", "warn", "train", "--config", ctx.source + "/configs/ddpg_book.toml",
                            "--run", os.path.join(d, "run"), "--plot-format", "none", "--budget-s", "60"]
                      + list(extra), d, fsize_kb)


def train_disk_full_runner(ctx, case, d):
    problems = []
    first = small_train(ctx, d, ["--episodes", "2"])
    if first.rc != 0:
        return "crash", ["setup training failed: %s" % first.stderr[-300:]]
    checkpoint = tree_digest(os.path.join(d, "run/checkpoint.pt"))
    result = small_train(ctx, d, ["--episodes", "4", "--resume"], fsize_kb=200)
    outcome = judge(case, result, problems)
    if tree_digest(os.path.join(d, "run/checkpoint.pt")) != checkpoint:
        problems.append("checkpoint.pt changed by a failed write")
    write(d, "run/checkpoint.pt.titanrl-tmp-%d-0" % dead_pid(), "what a killed run leaves\n")
    again = small_train(ctx, d, ["--episodes", "4", "--resume"])
    if again.rc != 0:
        problems.append("resume after the failed write fails: %s" % error_lines(again.stderr)[-1:])
    return outcome, problems


def concurrent_train_runner(ctx, case, d):
    argv = [ctx.binary, "--log-level", "warn", "train", "--config", ctx.source + "/configs/ddpg_book.toml",
            "--run", os.path.join(d, "run"), "--plot-format", "none", "--episodes", "3", "--budget-s", "60"]
    first = subprocess.Popen(argv, cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             preexec_fn=limits(None))
    deadline = time.monotonic() + 30
    while not os.path.exists(os.path.join(d, "run/.titanrl-train.lock")) and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    second = run_binary(ctx, argv[1:], d)
    out, err = first.communicate(timeout=CASE_TIMEOUT_S)
    problems = []
    outcomes = sorted([judge(case, Result(first.returncode, out.decode(), err.decode(), 0), problems),
                       judge(case, second, problems)])
    if outcomes != ["error", "run"]:
        problems.append("outcomes %s, expected one run and one refusal" % outcomes)
    elif "lock" not in second.stderr and "lock" not in err.decode():
        problems.append("the refusal does not name the lock")
    rows = open(os.path.join(d, "run/metrics.csv")).read().splitlines()
    if [r.split(",")[0] for r in rows[1:]] != [str(k) for k in range(1, len(rows))]:
        problems.append("metrics.csv rows interleaved: %s" % [r.split(",")[0] for r in rows[1:]])
    return outcomes[-1], problems


def killed_evaluate_runner(ctx, case, d):
    argv = [ctx.binary, "--log-level", "warn", "evaluate", "--policy", ctx.policy, "--baseline", ctx.baseline,
            "--scenarios", "nominal,dispersed", "--episodes", "400", "--threads", "1", "--out",
            os.path.join(d, "target")]
    problems = []
    write(d, "target/summary.json", "{}\n")
    write(d, "target/.titanrl-evaluate", "titanrl evaluate\n")
    before = tree_digest(os.path.join(d, "target"))
    victim = subprocess.Popen(argv, cwd=d, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              preexec_fn=limits(None))
    time.sleep(2.5)
    victim.kill()
    victim.wait()
    if tree_digest(os.path.join(d, "target")) != before:
        problems.append("the earlier report changed when its replacement was killed")
    # what a process killed while swapping would leave: the next run removes it
    dead = dead_pid()
    write(d, "target.titanrl-partial-%d/report.md" % dead, "half\n")
    write(d, "target.titanrl-old-%d/report.md" % dead, "old\n")
    result = run_binary(ctx, ["--log-level", "warn", "evaluate", "--policy", ctx.policy, "--baseline", ctx.baseline,
                              "--scenarios", "nominal", "--out", os.path.join(d, "target")], d)
    outcome = judge(case, result, problems)
    if not os.path.exists(os.path.join(d, "target/report.html")):
        problems.append("the second run wrote no report")
    return outcome, problems


def crash_cases(ctx):
    cases = []
    deep = "".join("[%s]\n" % ".".join(["a"] * n) for n in (1,)) + "[" + ".".join(["t"] * 30000) + "]\n"
    cases.append(Case("crashes", "config with a table header nested 30000 deep",
                      ["simulate", "--config", "{dir}/deep.toml", "--out", "{dir}/o"], ["error"],
                      setup=lambda d: write(d, "deep.toml", deep)))
    cases.append(Case("crashes", "config with inline tables nested 5000 deep",
                      ["simulate", "--config", "{dir}/deep.toml", "--out", "{dir}/o"], ["error"],
                      setup=lambda d: write(d, "deep.toml", "x = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n")))
    cases.append(Case("crashes", "config with arrays nested 100000 deep",
                      ["simulate", "--config", "{dir}/deep.toml", "--out", "{dir}/o"], ["error"],
                      setup=lambda d: write(d, "deep.toml", "x = " + "[" * 100000 + "]" * 100000 + "\n")))
    cases.append(Case("crashes", "a 40 MB config",
                      ["simulate", "--config", "{dir}/big.toml", "--out", "{dir}/o"], ["error"],
                      setup=lambda d: write(d, "big.toml", "# " + "x" * (40 << 20) + "\n")))
    cases.append(Case("crashes", "an unknown key holding a 200000-key table",
                      ["simulate", "--config", "{dir}/wide.toml", "--out", "{dir}/o"], ["error"],
                      setup=lambda d: write(d, "wide.toml", "[nonsense]\n" + "".join("k%d = %d\n" % (i, i) for i in range(200000)))))
    for flag in ("--thrust-step-n", "--alpha-step-deg"):
        for value in ("1e-300", "4.9e-324", "1e-12", "-0"):
            cases.append(Case("crashes", "constant-grid %s %s" % (flag, value),
                              ["constant-grid", "--config", ctx.source + "/configs/ddpg_landing.toml", flag, value],
                              ["error"]))
    for argv in (["policy", "{dir}/none.pt", "--state", "1", "2", "3"],
                 ["policy", "/dev/null", "--state", "2575", "0", "0"],
                 ["policy", "/", "--state", "2575", "0", "0"],
                 ["evaluate", "--policy", "/dev/zero", "--scenarios", "nominal", "--out", "{dir}/o"],
                 ["simulate", "--controls", "/dev/null", "--out", "{dir}/o"],
                 ["simulate", "--controls-from", "/proc/self/status", "--out", "{dir}/o"],
                 ["atmosphere", "--table", "/dev/urandom"],
                 ["atmosphere", "--table", "/"],
                 ["train", "--config", "/dev/zero", "--run", "{dir}/r"],
                 ["nonsense-command"], ["simulate", "--out"], ["--log-level", "loud", "land", "--out", "{dir}/o"]):
        cases.append(Case("crashes", " ".join(argv), argv, ["error"]))
    return cases


def resource_cases(ctx):
    cases = []
    bounded = [
        ["simulate", "--sample-interval-s", "1e-7", "--out", "{dir}/o"],
        ["simulate", "--sample-interval-s", "1e-300", "--out", "{dir}/o"],
        ["simulate", "--t-end-s", "1e308", "--thrust-n", "400", "--out", "{dir}/o"],
        ["simulate", "--t-end-s", "1e300", "--sample-interval-s", "1", "--out", "{dir}/o"],
        ["atmosphere", "--step-km", "1e-9", "--csv", "{dir}/a.csv"],
        ["atmosphere", "--max-altitude-km", "1e300", "--plot", "{dir}/a.png"],
        ["atmosphere", "--step-km", "1e-6", "--max-altitude-km", "1e5", "--csv", "{dir}/a.csv"],
        ["constant-grid", "--config", ctx.source + "/configs/ddpg_landing.toml", "--alpha-step-deg", "1e-9"],
        ["trim", "--duration-s", "1e300"],
        ["train", "--config", ctx.source + "/configs/ddpg_book.toml", "--episodes", "99999999999999999999",
         "--run", "{dir}/r"],
        ["train", "--config", ctx.source + "/configs/ddpg_book.toml", "--episodes", "2000000000", "--run", "{dir}/r"],
        ["train", "--config", ctx.source + "/configs/ddpg_book.toml", "--num-envs", "100000000", "--run", "{dir}/r"],
        ["train", "--config", ctx.source + "/configs/ddpg_book.toml", "--threads", "100000", "--run", "{dir}/r"],
        ["evaluate", "--policy", ctx.policy, "--episodes", "1000000000000", "--out", "{dir}/o"],
        ["evaluate", "--policy", ctx.policy, "--threads", "100000", "--out", "{dir}/o"],
        ["simulate", "--altitude-km", "", "--out", "{dir}/o"],
        ["simulate", "--altitude-km=", "--out", "{dir}/o"],
    ]
    for argv in bounded:
        cases.append(Case("resources", " ".join(argv), argv, ["error"]))
    config_bounds = {
        "training.replay_capacity = 100000000": "[training]\nreplay_capacity = 100000000\n",
        "training.replay_capacity = 1e8 (float)": "[training]\nreplay_capacity = 1e8\n",
        "training.num_envs = 1000000": "[training]\nnum_envs = 1000000\n",
        "ddpg.hidden_units = 100000000": "[ddpg]\nhidden_units = 100000000\n",
        "ddpg.minibatch_size = 1e9": "[ddpg]\nminibatch_size = 1000000000\n",
        "environment.max_steps = 1e12": "[environment]\nmax_steps = 1000000000000\n",
        "optimal_control.segments = 1e7": "[optimal_control]\nsegments = 10000000\n",
        "evaluation.episodes = 1e9": "[evaluation]\nepisodes = 1000000000\n",
        "atmosphere.table = a huge CSV": None,
    }
    for label, text in config_bounds.items():
        if text is None:
            continue
        cases.append(Case("resources", "config " + label,
                          ["train", "--config", "{dir}/c.toml", "--run", "{dir}/r", "--episodes", "1"], ["error"],
                          setup=lambda d, t=text: write(d, "c.toml", t)))
    cases.append(Case("resources", "atmosphere table of 3 million rows",
                      ["atmosphere", "--table", "{dir}/big.csv"], ["error"],
                      setup=lambda d: write(d, "big.csv", "altitude_km,density_kgm3,temperature_K,speed_of_sound_ms\n" +
                                            "".join("%d,1e-3,90,190\n" % i for i in range(3000000)))))
    return cases


# The flag values that are valid input, with the outcome they have: every other edge value of
# a numeric flag is a one-line error naming the flag. ("-0" is zero; "0x1p3" is strtod's 8;
# "1e-320" is a positive number; "1e308" is within a double's range.) Failures are runs that
# end as a runtime failure with one line: land from the ground does not touch down within its
# time, a trim with a vanishing wing does not converge, three IPOPT iterations do not solve.
EXPECTED_FLAG_OUTCOMES = dict(
    [((command, flag, value), "run")
     for command in ("simulate", "land")
     for flag, values in (("--altitude-km", ("-0", "1e-320", "0x1p3")), ("--alpha-deg", ("-0", "1e-320", "0x1p3")),
                          ("--thrust-n", ("-0", "1e-320", "0x1p3")), ("--t-end-s", ("1e-320", "0x1p3")),
                          ("--sample-interval-s", ("-0", "0x1p3", "1e308")), ("--rtol", ("1e-320",)))
     for value in values]
    + [(("land", "--altitude-km", v), "failure") for v in ("-0", "1e-320")]
    + [(("trim", flag, v), "run") for flag, values in (("--duration-s", ("1e-320", "0x1p3")),
                                                      ("--altitude-km", ("-0", "1e-320", "0x1p3")),
                                                      ("--wetted-area-m2", ("0x1p3",))) for v in values]
    + [(("trim", "--wetted-area-m2", "1e-320"), "failure")]
    + [(("atmosphere", "--altitude-km", v), "run") for v in ("-0", "1e-320", "0x1p3", "1e308", "-1e308")]
    + [(("atmosphere", "--step-km", v), "run") for v in ("0x1p3", "1e308")]
    + [(("atmosphere", "--max-altitude-km", v), "run") for v in ("0x1p3", "1e-320")]
    + [(("train", "--seed", "0"), "run")]
    + [(("train", "--budget-s", v), "run") for v in ("0x1p3", "-0", "1e-320")]
    + [(("evaluate", "--seed", "0"), "run"), (("evaluate", "--episodes", "0"), "run")]
    + [(("constant-grid", flag, v), "run") for flag in ("--alpha-step-deg", "--thrust-step-n")
       for v in ("0x1p3", "1e308")]
    + [(("policy", "--state", v), "run") for v in ("-0", "1e-320", "0x1p3")]
    + [(("optimize", "--start-time", v), "failure") for v in ("-0", "1e-320", "0x1p3")]
    # a budget of (nearly) nothing or 8 kg: one IPOPT iteration lands none softly
    + [(("optimize", "--budget-sweep", v), "failure") for v in ("-0", "1e-320", "0x1p3", "1,5")]
)

# String and enumerated flags: a value outside their set is a one-line error naming the flag.
ENUM_FLAGS = {
    "simulate": ["--method", "--plot-format", "--table"],
    "optimize": ["--solver", "--gradients", "--transcription", "--method", "--plot-format"],
    "evaluate": ["--contenders", "--scenarios", "--method", "--plot-format"],
    "atmosphere": ["--interpolation", "--table"],
    "train": ["--plot-format"],
}
ENUM_VALUES = ["nonsense", "", "IPOPT", " adams", "png,", "\n", "../../etc/passwd", "%s%n", "-"]


def flag_value_cases(ctx):
    """Every numeric flag of every command with values at and beyond the edges, and every
    string or enumerated flag with values outside its set."""
    base = {
        "simulate": ["simulate", "--t-end-s", "3000", "--sample-interval-s", "60", "--plot-format", "none",
                     "--out", "{dir}/o"],
        "land": ["land", "--plot-format", "none", "--out", "{dir}/o"],
        "trim": ["trim", "--duration-s", "600", "--plot-format", "none"],
        "atmosphere": ["atmosphere"],
        "train": ["train", "--config", ctx.source + "/configs/ddpg_book.toml", "--episodes", "1", "--budget-s", "20",
                  "--plot-format", "none", "--run", "{dir}/r"],
        "evaluate": ["evaluate", "--policy", ctx.policy, "--baseline", ctx.baseline, "--scenarios", "nominal",
                     "--episodes", "4", "--plot-format", "none", "--out", "{dir}/o"],
        "constant-grid": ["constant-grid", "--config", ctx.source + "/configs/ddpg_book.toml", "--alpha-step-deg", "45"],
        "policy": ["policy", ctx.policy],
        "optimize": ["optimize", "--max-iterations", "1", "--plot-format", "none", "--out", "{dir}/o"],
    }
    values = {
        "FLOAT": ["nan", "-inf", "inf", "1e308", "-1e308", "1e400", "-0", "1e-320", "abc", "1,5", "0x1p3", ""],
        "INT": ["-1", "0", "99999999999999999999", "-9223372036854775808", "1.5", "1e3", "0x10", "abc", ""],
    }
    rng = random.Random(20261215)
    cases = []
    for command, argv in base.items():
        help_text = subprocess.run([ctx.binary, command, "--help"], capture_output=True, text=True).stdout
        flags = re.findall(r"^\s+(--[a-z0-9-]+) (FLOAT|INT|UINT)(?: x (\d+))?", help_text, re.M)
        for flag, kind, count in flags:
            if flag in ("--state",):
                count = "5"  # the shipped policy observes five values
            if command == "optimize" and flag in ("--initial-state",):
                continue  # a state of three numbers: its own cases in cli_test
            kind = "INT" if kind == "UINT" else kind
            chosen = values[kind] if ctx.full else rng.sample(values[kind], 5 if command in ("simulate", "land") else 3)
            for value in chosen:
                rest = [a for a in argv]
                if flag in rest:  # replace the base's own value
                    i = rest.index(flag)
                    del rest[i:i + 2]
                n = int(count) if count else 1
                vals = [value] + ["2575"] * (n - 1) if n > 1 else [value]
                expect = [EXPECTED_FLAG_OUTCOMES.get((command, flag, value), "error")]
                cases.append(Case("flag values", "%s %s %r" % (command, flag, value),
                                  ["--log-level", "warn"] + rest + [flag] + vals, expect, field=flag))
        for flag in ENUM_FLAGS.get(command, []):
            for value in (ENUM_VALUES if ctx.full else rng.sample(ENUM_VALUES, 2)):
                rest = [a for a in argv]
                if flag in rest:
                    i = rest.index(flag)
                    del rest[i:i + 2]
                cases.append(Case("flag values", "%s %s %r" % (command, flag, value),
                                  ["--log-level", "warn"] + rest + [flag, value], ["error"], field=flag))
    return cases


def input_file_cases(ctx):
    cases = []
    solution = json.load(open(ctx.baseline))
    base_segment = solution["segments"][1]

    def solution_with(mutate):
        def setup(d):
            j = json.loads(json.dumps(solution))
            mutate(j)
            write(d, "solution.json", json.dumps(j) if not isinstance(j, str) else j)
        return setup

    mutations = {
        "segments[1].duration_s is a string": lambda j: j["segments"][1].__setitem__("duration_s", "x"),
        "segments[1].start_s is a string": lambda j: j["segments"][1].__setitem__("start_s", "x"),
        "segments[1].alpha_rad = 1000": lambda j: j["segments"][1].__setitem__("alpha_rad", 1000),
        "segments[1].thrust_n = -5": lambda j: j["segments"][1].__setitem__("thrust_n", -5),
        "segments[1].thrust_n = null": lambda j: j["segments"][1].__setitem__("thrust_n", None),
        "segments out of order": lambda j: j["segments"].__setitem__(1, dict(base_segment, start_s=-1e6)),
        "segments empty": lambda j: j.__setitem__("segments", []),
        "segments an object": lambda j: j.__setitem__("segments", {"a": 1}),
        "segments[0] a number": lambda j: j["segments"].__setitem__(0, 5),
        "initial_altitude_km = -3": lambda j: j.__setitem__("initial_altitude_km", -3),
        "initial_altitude_km missing": lambda j: j.pop("initial_altitude_km"),
        "initial_altitude_km = 1e308": lambda j: j.__setitem__("initial_altitude_km", 1e308),
        "config_toml not TOML": lambda j: j.__setitem__("config_toml", "[[[ nope"),
        "config_toml a number": lambda j: j.__setitem__("config_toml", 7),
        "segments[2].ends unknown": lambda j: j["segments"][2].__setitem__("ends", "whenever"),
        "a million segments": lambda j: j.__setitem__("segments", [dict(base_segment, start_s=float(i)) for i in range(1000000)]),
    }
    raw = {"not JSON": "{segments: [", "empty file": "", "a JSON array": "[1, 2]", "a JSON string": '"x"',
           "nested 100000 deep": "[" * 100000 + "]" * 100000, "NaN literal": '{"segments": [{"start_s": NaN}]}'}
    for label, mutate in mutations.items():
        setup = solution_with(mutate)
        for argv in (["simulate", "--controls-from", "{dir}/solution.json", "--out", "{dir}/o"],
                     ["evaluate", "--policy", ctx.policy, "--baseline", "{dir}/solution.json", "--scenarios",
                      "nominal", "--out", "{dir}/o"]):
            # evaluate's re-planning guidance solves the config_toml's problem: a broken one is an
            # error there (the open-loop plan alone would fly the segments only)
            expect = ["error", "run"] if label == "config_toml not TOML" and argv[0] == "evaluate" else ["error"]
            cases.append(Case("input files", "solution.json %s (%s)" % (label, argv[0]),
                              ["--log-level", "warn"] + argv, expect, setup=setup))
    for label, text in raw.items():
        cases.append(Case("input files", "solution.json %s" % label,
                          ["simulate", "--controls-from", "{dir}/solution.json", "--out", "{dir}/o"], ["error"],
                          setup=lambda d, t=text: write(d, "solution.json", t)))
        cases.append(Case("input files", "optimize warm start from solution.json %s" % label,
                          ["optimize", "--config", "{dir}/o.toml", "--out", "{dir}/o"], ["error"],
                          setup=lambda d, t=text: (write(d, "solution.json", t), write(
                              d, "o.toml", open(ctx.source + "/configs/optimal_landing.toml").read().replace(
                                  "[optimal_control]\n", "[optimal_control]\nwarm_start = \"%s/solution.json\"\n" % d, 1)))))

    csvs = {
        "non-numeric cell": "t_s,alpha_rad,thrust_n\n0,0.5,100\n10,x,100\n",
        "out of order": "t_s,alpha_rad,thrust_n\n0,0.5,100\n10,0.5,100\n5,0.5,100\n",
        "alpha 1000": "t_s,alpha_rad,thrust_n\n0,1000,100\n",
        "negative thrust": "t_s,alpha_rad,thrust_n\n0,0.5,-1\n",
        "nan": "t_s,alpha_rad,thrust_n\n0,nan,100\n",
        "missing column": "t_s,alpha_rad\n0,0.5\n",
        "header only": "t_s,alpha_rad,thrust_n\n",
        "binary": "\x00\x01\x02\xff" * 100,
        "starts at 5 s": "t_s,alpha_rad,thrust_n\n5,0.5,100\n",
        "extra cell": "t_s,alpha_rad,thrust_n\n0,0.5,100,7\n",
    }
    for label, text in csvs.items():
        cases.append(Case("input files", "controls CSV %s" % label,
                          ["simulate", "--controls", "{dir}/c.csv", "--out", "{dir}/o"], ["error"],
                          setup=lambda d, t=text: write(d, "c.csv", t)))
    tables = {
        "non-numeric density": "altitude_km,density_kgm3,temperature_K,speed_of_sound_ms\n0,5.4,94,190\n10,x,90,190\n",
        "negative density": "altitude_km,density_kgm3,temperature_K,speed_of_sound_ms\n0,5.4,94,190\n10,-1,90,190\n",
        "altitudes not increasing": "altitude_km,density_kgm3,temperature_K,speed_of_sound_ms\n0,5.4,94,190\n10,3,90,190\n5,2,90,190\n",
        "one row": "altitude_km,density_kgm3,temperature_K,speed_of_sound_ms\n0,5.4,94,190\n",
        "empty": "",
        "zero temperature": "altitude_km,density_kgm3,temperature_K,speed_of_sound_ms\n0,5.4,0,190\n10,3,90,190\n",
        "inf altitude": "altitude_km,density_kgm3,temperature_K,speed_of_sound_ms\n0,5.4,94,190\ninf,3,90,190\n",
        "wrong header": "a,b,c\n0,5.4,94,190\n10,3,90,190\n",
    }
    for label, text in tables.items():
        cases.append(Case("input files", "atmosphere table %s" % label,
                          ["atmosphere", "--table", "{dir}/t.csv"], ["error"],
                          setup=lambda d, t=text: write(d, "t.csv", t)))
        cases.append(Case("input files", "atmosphere table %s in a config" % label,
                          ["simulate", "--config", "{dir}/c.toml", "--out", "{dir}/o"], ["error"],
                          setup=lambda d, t=text: (write(d, "t.csv", t),
                                                   write(d, "c.toml", '[atmosphere]\ntable = "%s/t.csv"\n' % d))))
        cases.append(Case("input files", "evaluation table %s in a training config" % label,
                          ["train", "--config", "{dir}/c.toml", "--run", "{dir}/r", "--episodes", "1"], ["error"],
                          setup=lambda d, t=text: (write(d, "t.csv", t), write(
                              d, "c.toml", '[evaluation]\natmosphere_tables = ["%s/t.csv"]\n' % d))))

    # policies: flipped bytes, truncations and other files where a policy should be
    policy_bytes = open(ctx.policy, "rb").read()
    rng = random.Random(15)

    def policy_variant(data):
        return lambda d: write(d, "p.pt", data, "wb")

    variants = {"empty": b"", "truncated to half": policy_bytes[: len(policy_bytes) // 2],
                "truncated by 1 byte": policy_bytes[:-1], "a text file": b"hello\n",
                "a zip of nothing": b"PK\x05\x06" + b"\x00" * 18}
    for k in range(12):
        data = bytearray(policy_bytes)
        for _ in range(64 if k < 6 else 1):
            i = rng.randrange(len(data))
            data[i] ^= 0xFF
        variants["%d flipped byte(s), draw %d" % (64 if k < 6 else 1, k)] = bytes(data)
    reference = subprocess.run([ctx.binary, "policy", ctx.policy, "--state", "2600", "-0.01", "0.5", "0.3", "0.8"],
                               capture_output=True, text=True).stdout

    def same_action(d, result):
        # a flip in bytes that no record covers (alignment padding) leaves the policy intact
        if result.rc == 0 and result.stdout.replace(d + "/p.pt", "P") != reference.replace(ctx.policy, "P"):
            return "a corrupted policy loaded and acts differently: %r" % result.stdout[:200]
        return None

    for label, data in variants.items():
        expect = ["error", "run"] if "1 flipped" in label else ["error"]
        cases.append(Case("input files", "policy %s (policy)" % label,
                          ["policy", "{dir}/p.pt", "--state", "2600", "-0.01", "0.5", "0.3", "0.8"], expect,
                          setup=policy_variant(data), check=same_action))
        cases.append(Case("input files", "policy %s (evaluate)" % label,
                          ["--log-level", "warn", "evaluate", "--policy", "{dir}/p.pt", "--baseline", ctx.baseline,
                           "--scenarios", "nominal", "--out", "{dir}/o"], ["error"] if len(expect) == 1 else expect,
                          setup=policy_variant(data)))
    if ctx.torch:
        scripts = {
            "raises in forward for one row": "if x.size(0) == 1:\n            raise RuntimeError('boom')\n        ",
            "returns NaN": "return torch.full((x.size(0), 2), float('nan'))\n        ",
            "returns a wrong shape for one row": "if x.size(0) == 1:\n            return torch.zeros(3, 3)\n        ",
        }
        for label, body in scripts.items():
            cases.append(Case("input files", "python-scripted policy that %s" % label,
                              ["policy", "{dir}/p.pt", "--state", "2600", "-0.01", "0.5"], ["error"],
                              setup=lambda d, b=body: scripted_policy(ctx, d, b)))
    # checkpoints: corrupted and truncated
    for label, corrupt in {"truncated": lambda b: b[: len(b) // 3], "64 flipped bytes": flip(64),
                           "empty": lambda b: b""}.items():
        cases.append(Case("input files", "checkpoint %s, then --resume" % label, None, ["error"],
                          runner=lambda ctx, case, d, c=corrupt: corrupt_checkpoint_runner(ctx, case, d, c)))
    cases.append(Case("input files", "evaluations.csv with a non-numeric episode, then --resume", None, ["error"],
                      runner=lambda ctx, case, d: corrupt_checkpoint_runner(ctx, case, d, None, evaluations=True)))
    # configs: every key of the effective config with a wrong value
    cases += config_mutation_cases(ctx)
    return cases


def flip(n):
    def corrupt(b):
        data = bytearray(b)
        r = random.Random(n)
        for _ in range(n):
            i = r.randrange(len(data))
            data[i] ^= 0xFF
        return bytes(data)
    return corrupt


def scripted_policy(ctx, d, body):
    script = """
import torch, json
class P(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.m = json.dumps({"format": "titanrl-policy", "actions": [
            {"name": "alpha_rad", "low": 0.0, "high": 0.785398}, {"name": "thrust_n", "low": 0.0, "high": 400.0}]})
    def forward(self, x):
        %sreturn torch.zeros(x.size(0), 2)
    @torch.jit.export
    def metadata(self) -> str:
        return self.m
torch.jit.script(P()).save(%r)
""" % (body, os.path.join(d, "p.pt"))
    # TorchScript compiles from the source file, so the script is a file
    subprocess.run(["/usr/bin/python3", write(d, "make_policy.py", script)], check=True, capture_output=True)


def corrupt_checkpoint_runner(ctx, case, d, corrupt, evaluations=False):
    first = small_train(ctx, d, ["--episodes", "2"])
    if first.rc != 0:
        return "crash", ["setup training failed: %s" % first.stderr[-300:]]
    if evaluations:
        path = os.path.join(d, "run/evaluations.csv")
        lines = open(path).read().splitlines()
        lines[1] = "x" + lines[1]
        open(path, "w").write("\n".join(lines) + "\n")
    else:
        path = os.path.join(d, "run/checkpoint.pt")
        data = open(path, "rb").read()
        open(path, "wb").write(corrupt(data))
    problems = []
    result = small_train(ctx, d, ["--episodes", "4", "--resume"])
    outcome = judge(case, result, problems)
    if evaluations and outcome == "error" and "row" not in result.stderr:
        problems.append("the message does not name the row")
    return outcome, problems


# The config values of the wrong kind or range that are valid input after all, with their
# outcome: every other one is a one-line error naming the key.
# Each is within its key's rule (a number > 0 with no upper bound, a boolean key given a
# boolean, a path that only optimize reads), and `simulate` flies none of the sections that would
# use it (optimal_control, environment, ddpg, noise, training, evaluation, guidance), or it bounds
# nothing: a huge step, sample interval, budget or penalty means none. Measured by setting each
# key of the effective config to each wrong value in turn: every other combination is an error
# that names the key.
EXPECTED_CONFIG_OUTCOMES = dict(
    [("%s = true" % key, "run") for key in (
        "vehicle.constant_mass",
        "evaluation.oracle",
        "guidance.estimate_density",
        "guidance.free_horizon",
        "optimal_control.free_horizon",
        "training.keep_best_policies",
        "training.stop_on_average_reward",
        "vehicle.hypersonic.enabled",
    )]
    + [("%s = 1e308" % key, "run") for key in (
        "ddpg.actor_lr",
        "ddpg.critic_lr",
        "ddpg.grad_clip_norm",
        "ddpg.preactivation_penalty",
        "ddpg.target_noise",
        "ddpg.target_noise_clip",
        "environment.failure_penalty",
        "environment.grow_above_km",
        "environment.heat_rate_weight",
        "environment.heat_reference",
        "environment.heat_weight",
        "environment.propellant_weight",
        "environment.max_altitude_km",
        "environment.max_horizontal_speed_ms",
        "environment.max_vertical_speed_ms",
        "environment.shrink_below_km",
        "environment.soft_landing_bonus",
        "environment.step_limit_penalty",
        "environment.touchdown_exp_rate",
        "environment.touchdown_exp_weight",
        "environment.touchdown_speed_penalty",
        "evaluation.density_scale_max",
        "evaluation.wide.density_scale_max",
        "evaluation.profile.density_scale_max",
        "evaluation.winds.density_scale_max",
        "evaluation.sensing.density_scale_max",
        "evaluation.actuation.density_scale_max",
        "evaluation.all.density_scale_max",
        "evaluation.max_horizontal_speed_ms",
        "evaluation.max_vertical_speed_ms",
        "evaluation.oracle_max_solve_s",
        "guidance.density_fade_km",
        "guidance.density_filter_time_s",
        "guidance.max_approach_s",
        "guidance.max_replan_s",
        "guidance.min_measured_acceleration_ms2",
        "guidance.replan_interval_s",
        "integrator.max_step_s",
        "noise.sigma",
        "optimal_control.clearance_m",
        "optimal_control.constraint_margin",
        "optimal_control.constraint_tolerance",
        "optimal_control.flare_altitude_max_m",
        "optimal_control.grid_factor",
        "optimal_control.guess_alpha_deg",
        "optimal_control.guess_approach_alpha_deg",
        "optimal_control.guess_flare_alpha_deg",
        "optimal_control.guess_thrust_n",
        "optimal_control.horizon_s",
        "optimal_control.horizon_scale_max",
        "optimal_control.initial_altitude_km",
        "optimal_control.lbfgs_initial_hessian",
        "optimal_control.max_approach_s",
        "optimal_control.max_flare_s",
        "optimal_control.max_horizontal_speed_ms",
        "optimal_control.max_vertical_speed_ms",
        "optimal_control.max_wall_s",
        "optimal_control.slsqp_ftol_rel",
        "optimal_control.tolerance",
        "optimal_control.touchdown_speed_weight",
        "simulation.sample_interval_s",
        "training.behaviour_cloning_half_life_updates",
        "training.behaviour_cloning_lr",
        "training.stop_average_reward",
    )]
    + [("%s = -1e308" % key, "run") for key in (
        "optimal_control.guess_alpha_deg",
        "optimal_control.guess_approach_alpha_deg",
        "optimal_control.guess_flare_alpha_deg",
        "optimal_control.guess_thrust_n",
        "training.stop_average_reward",
    )]
    + [("%s = \"text\"" % key, "run") for key in (
        "optimal_control.warm_start",
    )]
)


def config_mutation_cases(ctx):
    """Each key of the default effective config set to a value of the wrong kind or range."""
    d = tempfile.mkdtemp(prefix="titanrl_fuzz_")
    try:
        subprocess.run([ctx.binary, "--log-level", "warn", "simulate", "--t-end-s", "10", "--plot-format", "none",
                        "--out", d + "/o"], capture_output=True, check=True)
        text = open(d + "/o/config.toml").read()
    finally:
        shutil.rmtree(d, ignore_errors=True)
    section, keys = "", []
    for line in text.splitlines():
        m = re.match(r"^\[([a-z_.]+)\]", line)
        if m:
            section = m.group(1)
            continue
        m = re.match(r"^([a-z0-9_]+) = (.*)$", line)
        if m and section:
            keys.append((section, m.group(1), m.group(2)))
    wrong = ['"text"', "-1e308", "1e308", "nan", "[1, 2]", "{ a = 1 }", "true"]
    rng = random.Random(7)
    cases = []
    for section, key, value in keys:
        for w in rng.sample(wrong, 3 if ctx.full else 1):
            if w == value:
                continue
            body = "[%s]\n%s = %s\n" % (section, key, w)
            expect = EXPECTED_CONFIG_OUTCOMES.get("%s.%s = %s" % (section, key, w), "error")
            cases.append(Case("config", "%s.%s = %s" % (section, key, w),
                              ["--log-level", "warn", "simulate", "--config", "{dir}/c.toml", "--t-end-s", "3000",
                               "--plot-format", "none", "--out", "{dir}/o"], [expect],
                              setup=lambda dd, b=body: write(dd, "c.toml", b), field=key))
    for label, body in {"an unknown section": "[nonsense]\nx = 1\n", "an unknown key": "[vehicle]\nmasss_kg = 1\n",
                        "a duplicate key": "[vehicle]\nmass_kg = 1\nmass_kg = 2\n",
                        "a string with a quote and backslash in table":
                            '[atmosphere]\ntable = "a\\"b\\\\c"\n',
                        "invalid UTF-8": "[vehicle]\n# \xff\xfe\n", "a NUL byte": "[vehicle]\nmass_kg = 1\x00\n"}.items():
        cases.append(Case("config", label, ["simulate", "--config", "{dir}/c.toml", "--out", "{dir}/o"], ["error"],
                          setup=lambda dd, b=body: write(dd, "c.toml", b.encode("latin-1", "ignore")
                                                          if "\xff" in b else b.encode(), "wb")))
    return cases


def sweep_cases(ctx):
    """Hostile sweep files and sweep directories: one line and exit 2 before any training."""
    head = ('config = "%s/configs/ddpg_landing.toml"\nseeds = [1]\n[budget]\nepisodes = 1\n'
            '[evaluation]\ncases = 1\nbaseline = "%s"\n' % (ctx.source, ctx.baseline))
    texts = {
        "not TOML": "config = [",
        "empty": "",
        "binary": "\x00\x01\x02\xff" * 100,
        "2 MB": "# " + "x" * (2 << 20),
        "deeply nested tables": head + "[grid]\n" + "a." * 2000 + "b = [1]\n",
        "seeds = 2^63": head.replace("seeds = [1]", "seeds = [9223372036854775807, -9223372036854775808]"),
        "seeds a string": head.replace("seeds = [1]", 'seeds = "1,2"'),
        "seeds empty": head.replace("seeds = [1]", "seeds = []"),
        "budget wall_s nan": head.replace("episodes = 1", "wall_s = nan"),
        "budget wall_s inf": head.replace("episodes = 1", "wall_s = inf"),
        "budget episodes 1e12": head.replace("episodes = 1", "episodes = 1000000000000"),
        "evaluation cases -1": head.replace("cases = 1", "cases = -1"),
        "a grid of 2^20 configurations": head + "[grid]\n" + "".join(
            "ddpg.%s = [%s]\n" % (k, ", ".join(str(0.1 + i / 100) for i in range(32)))
            for k in ("tau", "actor_lr", "critic_lr", "discount")),
        "a trial name with a path": head + '[[trials]]\nname = "../../etc"\n',
        "a trial name with a shell command": head + '[[trials]]\nname = "$(touch {canary})"\n',
        "an override of an unknown key": head + "[[trials]]\nddpg.warp_drive = 1\n",
        "an override of a whole section": head + "[[trials]]\nddpg = 1\n",
        "an override of training.seed": head + "[[trials]]\ntraining.seed = 2\n",
        "grid and trials": head + "[grid]\nddpg.tau = [0.1]\n[[trials]]\nname = \"x\"\n",
        "base config missing": head.replace("configs/ddpg_landing.toml", "configs/none.toml"),
        "base config a directory": head.replace("configs/ddpg_landing.toml", "configs"),
        "baseline /dev/zero": head.replace(ctx.baseline, "/dev/zero"),
        "baseline a policy": head.replace(ctx.baseline, ctx.policy),
    }
    cases = []
    for label, text in texts.items():
        mode = "wb" if label == "binary" else "w"
        data = text.encode("latin-1") if mode == "wb" else text
        cases.append(Case("sweep files", "sweep file: %s" % label,
                          ["sweep", "--spec", "{dir}/s.toml", "--out", "{dir}/sweep"], ["error"],
                          setup=lambda d, t=data, m=mode: write(d, "s.toml", t, m),
                          check=lambda d, r: "the sweep directory was created" if os.path.exists(
                              os.path.join(d, "sweep")) else None))

    def foreign(d):
        write(d, "s.toml", head)
        write(d, "sweep/notes.txt", "mine\n")

    def link(d):
        write(d, "s.toml", head)
        os.makedirs(os.path.join(d, "elsewhere"))
        os.symlink(os.path.join(d, "elsewhere"), os.path.join(d, "sweep"))

    for label, setup in {"--out holds files no sweep wrote": foreign,
                         "--out is a symlink": link,
                         "--out is a file": lambda d: (write(d, "s.toml", head), write(d, "sweep", "x"))}.items():
        cases.append(Case("sweep files", "sweep: %s" % label,
                          ["sweep", "--spec", "{dir}/s.toml", "--out", "{dir}/sweep"], ["error"], setup=setup,
                          protect="sweep" if label != "--out is a symlink" else None))
    cases.append(Case("sweep files", "sweep: --spec missing", ["sweep", "--spec", "{dir}/none.toml", "--out", "{dir}/o"],
                      ["error"]))
    cases.append(Case("sweep files", "sweep: --spec a directory", ["sweep", "--spec", "{dir}", "--out", "{dir}/o"],
                      ["error"]))
    return cases


# --- integrity, second round: names, single-file outputs, encodings, overrides, controls,
# standard output, messages, sweep records, signals, MPI and the Python module ---------------

def file_kind(path):
    """What a path is, for checks that a special file was left as it was."""
    if not os.path.lexists(path):
        return "absent"
    st = os.lstat(path)
    kind = stat.S_IFMT(st.st_mode)
    digest = tree_digest(path) if stat.S_ISREG(kind) or stat.S_ISDIR(kind) or stat.S_ISLNK(kind) else ""
    return "%o:%d:%s" % (kind, st.st_rdev, digest)


def unchanged_check(rels):
    """A check that every named path is as the setup left it (recorded by the setup)."""
    def check(d, result):
        with open(os.path.join(d, ".kinds.json")) as f:
            before = json.load(f)
        changed = [r for r in rels if file_kind(os.path.join(d, r)) != before[r]]
        return "changed although it had to be kept: %s" % changed if changed else None
    return check


def record_kinds(d, rels):
    with open(os.path.join(d, ".kinds.json"), "w") as f:
        json.dump({r: file_kind(os.path.join(d, r)) for r in rels}, f)


# names a user may give files beside an output "e"; none of them is a temporary of titanrl's
USER_NAMES = ["evaluation.tmp-77777", "eval.old-2023", "e.tmp-1", "e.old-1", "e.partial-1", "e.tmp-1-0",
              "e.tmp-99999999999999999999", "e.titanrl-tmp-99999999999999999999-0", "e.titanrl-old-abc",
              "e.titanrl-tmp-1", "e.titanrl-partial-1-2", "e.titanrl-old-0", "e.TITANRL-OLD-1",
              "e.titanrl-plot-1-1.png", ".titanrl-plot-1-1.pdf"]


def name_cases(ctx):
    """Stale-temporary cleanup touches only the names titanrl generates, of dead processes."""
    cases = []
    commands = {
        "simulate": ["simulate", "--t-end-s", "10", "--plot-format", "none"],
        "land": ["land", "--plot-format", "none"],
        "evaluate": ["evaluate", "--policy", ctx.policy, "--baseline", ctx.baseline, "--scenarios", "nominal",
                     "--plot-format", "none"],
    }

    def user_files(d):
        for name in USER_NAMES:
            write(d, name, "mine: " + name + "\n")
        record_kinds(d, USER_NAMES)

    for command, argv in commands.items():
        cases.append(Case("names", "%s --out e beside files named like temporaries" % command,
                          ["--log-level", "warn"] + argv + ["--out", "{dir}/e"], ["run"], setup=user_files,
                          check=unchanged_check(USER_NAMES)))

    def live_owner(d):
        # a temporary of a process that still runs (this one) is not stale
        write(d, "e.titanrl-tmp-%d-0" % os.getpid(), "being written\n")
        write(d, "e.titanrl-partial-%d/x" % os.getpid(), "being staged\n")
        record_kinds(d, ["e.titanrl-tmp-%d-0" % os.getpid(), "e.titanrl-partial-%d" % os.getpid()])

    def live_check(d, result):
        names = ["e.titanrl-tmp-%d-0" % os.getpid(), "e.titanrl-partial-%d" % os.getpid()]
        why = unchanged_check(names)(d, result)
        for n in names:  # this process owns them: it removes them before the leftover check
            shutil.rmtree(os.path.join(d, n), ignore_errors=True)
            if os.path.exists(os.path.join(d, n)):
                os.remove(os.path.join(d, n))
        return why

    cases.append(Case("names", "simulate --out e beside a live process's temporaries",
                      ["--log-level", "warn"] + commands["simulate"] + ["--out", "{dir}/e"], ["run"],
                      setup=live_owner, check=live_check))

    def set_aside_only_copy(d):
        # a process killed between moving its previous output aside and moving the new one in
        dead = dead_pid()
        write(d, "e.titanrl-old-%d/report.md" % dead, "the previous report\n")
        write(d, "e.titanrl-old-%d/.titanrl-evaluate" % dead, "titanrl evaluate\n")
        write(d, "e.titanrl-partial-%d/report.md" % dead, "half\n")

    def restored(d, result):
        path = os.path.join(d, "e/report.md")
        if not os.path.exists(path) or open(path).read() != "the previous report\n":
            return "the only copy of the previous output was not put back"
        return None

    cases.append(Case("names", "a set-aside previous output with no target is restored, then refused",
                      ["--log-level", "warn"] + commands["simulate"] + ["--out", "{dir}/e"], ["error"],
                      setup=set_aside_only_copy, check=restored, field="--out"))
    cases.append(Case("names", "files named like temporaries inside a run survive --resume", None, ["run"],
                      runner=run_dir_names_runner))
    return cases


def run_dir_names_runner(ctx, case, d):
    first = small_train(ctx, d, ["--episodes", "1"])
    if first.rc != 0:
        return "crash", ["setup training failed: %s" % first.stderr[-300:]]
    names = ["run/metrics.csv.old-2023", "run/checkpoint.pt.tmp-1", "run/policy.pt.partial-3",
             "run/notes.titanrl-tmp-x-0", "run/policy.pt.titanrl-tmp-99999999999999999999-1"]
    for n in names:
        write(d, n, "mine\n")
    write(d, "run/checkpoint.pt.titanrl-tmp-%d-0" % dead_pid(), "what a killed run leaves\n")
    record_kinds(d, names)
    problems = []
    result = small_train(ctx, d, ["--episodes", "2", "--resume"])
    outcome = judge(case, result, problems)
    why = unchanged_check(names)(d, result)
    if why:
        problems.append(why)
    return outcome, problems


def single_file_cases(ctx):
    """Single-file outputs replace only a missing path, an empty file or their own kind."""
    cases = []
    kinds = {
        "a FIFO": lambda p: os.mkfifo(p),
        "a directory": lambda p: os.makedirs(os.path.join(p, "inside")),
        "a symlink to a file": lambda p: (write(os.path.dirname(p), "linked.txt", "mine\n"),
                                          os.symlink(os.path.join(os.path.dirname(p), "linked.txt"), p)),
        "a dangling symlink": lambda p: os.symlink(os.path.join(os.path.dirname(p), "nowhere"), p),
        "a policy": lambda p: shutil.copy(ctx.policy, p),
        "a checkpoint": lambda p: write(os.path.dirname(p), os.path.basename(p), "PK\x03\x04 a checkpoint\n"),
        "a metrics.csv": lambda p: write(os.path.dirname(p), os.path.basename(p), "episode,steps\n1,2\n"),
        "a user's text": lambda p: write(os.path.dirname(p), os.path.basename(p), "my notes\n"),
        "a solution.json": lambda p: shutil.copy(ctx.baseline, p),
    }
    if os.geteuid() == 0:
        kinds["a character device (/dev/null's)"] = lambda p: os.mknod(p, stat.S_IFCHR | 0o644, os.makedev(1, 3))
    outputs = {
        "atmosphere --csv": (["atmosphere", "--table", "yelle1997_avg", "--step-km", "100", "--csv"], "out.csv", "--csv"),
        "atmosphere --plot": (["atmosphere", "--table", "yelle1997_avg", "--step-km", "100", "--plot"], "out.png",
                              "--plot"),
        "train --write-demonstrations": (["--log-level", "warn", "train", "--config",
                                          ctx.source + "/configs/ddpg_landing_optimal.toml",
                                          "--write-demonstrations"], "out.json", "--write-demonstrations"),
    }
    for label, (argv, name, flag) in outputs.items():
        for kind, make in kinds.items():
            def setup(d, make=make, name=name):
                make(os.path.join(d, name))
                record_kinds(d, [name, "linked.txt"])
            cases.append(Case("single files", "%s over %s" % (label, kind), argv + ["{dir}/" + name], ["error"],
                              setup=setup, check=unchanged_check([name, "linked.txt"]), field=flag))
        cases.append(Case("single files", "%s into a missing directory" % label,
                          argv + ["{dir}/missing/" + name], ["error"], field=flag))
    # what they may replace: their own earlier output, an empty file
    for label, rel in (("its own earlier CSV", "out.csv"), ("an empty file", "out.csv")):
        def setup(d, label=label):
            if label == "an empty file":
                write(d, "out.csv", "")
            else:
                subprocess.run([ctx.binary, "atmosphere", "--table", "yelle1997_min", "--step-km", "200", "--csv",
                                os.path.join(d, "out.csv")], capture_output=True, check=True)

        def replaced(d, result):
            text = open(os.path.join(d, "out.csv")).read()
            return None if "yelle1997_avg" in text else "out.csv was not replaced"
        cases.append(Case("single files", "atmosphere --csv over %s" % label,
                          ["atmosphere", "--table", "yelle1997_avg", "--step-km", "100", "--csv", "{dir}/out.csv"],
                          ["run"], setup=setup, check=replaced))
    cases.append(Case("single files", "atmosphere --plot over its own earlier figure",
                      ["atmosphere", "--table", "yelle1997_avg", "--step-km", "100", "--plot", "{dir}/out.png"],
                      ["run"], setup=lambda d: subprocess.run(
                          [ctx.binary, "atmosphere", "--step-km", "200", "--plot", os.path.join(d, "out.png")],
                          capture_output=True, check=True)))
    return cases


NOT_UTF8 = "\udcff\udcfe"  # the bytes ff fe (surrogateescape): not UTF-8


def encoding_cases(ctx):
    """Paths and values that are not UTF-8 are refused up front (exit 2, nothing written)."""
    cases = []
    bad = "{dir}/x_" + NOT_UTF8
    argvs = {
        "evaluate --out": (["evaluate", "--policy", ctx.policy, "--scenarios", "nominal", "--out", bad], "--out"),
        "evaluate --policy": (["evaluate", "--policy", bad + ".pt", "--scenarios", "nominal", "--out", "{dir}/o"],
                              "--policy"),
        "simulate --config": (["simulate", "--config", bad + ".toml", "--out", "{dir}/o"], "--config"),
        "simulate --out": (["simulate", "--t-end-s", "10", "--out", bad], "--out"),
        "train --run": (["train", "--config", ctx.source + "/configs/ddpg_book.toml", "--episodes", "1", "--run", bad],
                        "--run"),
        "sweep --out": (["sweep", "--spec", ctx.source + "/configs/sweeps/caps.toml", "--out", bad], "--out"),
        "optimize --out": (["optimize", "--out", bad], "--out"),
        "atmosphere --csv": (["atmosphere", "--csv", bad + ".csv"], "--csv"),
        "policy PATH": (["policy", bad + ".pt", "--state", "2600", "0", "1"], "policy"),
        "--set value": (["simulate", "--t-end-s", "10", "--set", "atmosphere.table=" + NOT_UTF8, "--out", "{dir}/o"],
                        "--set"),
        "--only-cases": (["evaluate", "--policy", ctx.policy, "--only-cases", NOT_UTF8, "--out", "{dir}/o"],
                         "--only-cases"),
    }

    def nothing_written(d, result):
        made = [n for n in os.listdir(d) if n not in ("o",) and not n.startswith(".")]
        made = [n for n in made if n.startswith("x_") or n == "o"]
        return "written although refused: %r" % made if made else None

    for label, (argv, field) in argvs.items():
        if label == "simulate --config":
            setup = lambda d: open(os.path.join(d, "x_").encode() + b"\xff\xfe.toml", "w").write(
                "[simulation]\nt_end_s = 10.0\n")
        else:
            setup = None
        cases.append(Case("encodings", label + " not UTF-8", argv, ["error"], setup=setup,
                          check=nothing_written if label != "simulate --config" else None, field=field))
    return cases


def override_cases(ctx):
    """--set: one SECTION.KEY=VALUE on one line, a TOML value or a bare word."""
    base = ["--log-level", "warn", "simulate", "--t-end-s", "10", "--plot-format", "none", "--out", "{dir}/o"]
    bad = {
        "a newline and a second key": ("simulation.t_end_s=100\nvehicle.mass_kg=-5", "simulation.t_end_s"),
        "a carriage return": ("simulation.t_end_s=100\r", "simulation.t_end_s"),
        "a tab inside": ("simulation.t_end_s=1\t00", "simulation.t_end_s"),
        "a control character": ("simulation.t_end_s=\x01", "simulation.t_end_s"),
        "two TOML keys": ("simulation.t_end_s=1 x = 2", "simulation.t_end_s"),
        "no equals sign": ("simulation.t_end_s", "override"),
        "no key": ("=100", "override"),
        "no section": ("t_end_s=100", "override"),
        "upper case": ("SIMULATION.T_END_S=100", "override"),
        "an empty value": ("simulation.t_end_s=", "simulation.t_end_s"),
        "an unknown key": ("simulation.t_end=100", "simulation.t_end"),
        "an unknown section": ("simulations.t_end_s=100", "simulations"),
        "a section set to a value": ("vehicle=1", "override"),
        "a key below a value": ("simulation.t_end_s.x=1", "simulation.t_end_s"),
        "a string for a number": ('simulation.t_end_s="100"', "simulation.t_end_s"),
        "a bare word for a number": ("simulation.t_end_s=hundred", "simulation.t_end_s"),
        "an array for a number": ("simulation.t_end_s=[100]", "simulation.t_end_s"),
        "beyond a double": ("simulation.t_end_s=1e400", "simulation.t_end_s"),
        "nan": ("simulation.t_end_s=nan", "simulation.t_end_s"),
        "5000 characters": ("simulation.t_end_s=" + "1" * 5000, "simulation.t_end_s"),
        "an unterminated string": ('atmosphere.table="yelle', "atmosphere.table"),
    }
    cases = []
    for label, (value, field) in bad.items():
        cases.append(Case("overrides", "--set %s" % label, base + ["--set", value], ["error"], field=field))
    for label, value in {"a number": "simulation.t_end_s=20", "spaces around": "simulation.t_end_s = 20",
                         "a bare word": "atmosphere.table=yelle1997_min",
                         "a quoted string": 'atmosphere.table="yelle1997_max"'}.items():
        cases.append(Case("overrides", "--set %s" % label, base + ["--set", value], ["run"],
                          check=exists_check("o/summary.json")))
    return cases


def control_cases(ctx):
    """Control schedules meet the flight's bounds: |alpha| <= pi/2, thrust in [0, 1e6] N."""
    cases = []
    rows = {"thrust 2e6 N": ("0,0.1,2e6", "thrust_n"), "thrust 1e308 N": ("0,0.1,1e308", "thrust_n"),
            "negative thrust": ("0,0.1,-1", "thrust_n"), "alpha 2 rad": ("0,2,100", "alpha_rad"),
            "alpha -1.6 rad": ("0,-1.6,100", "alpha_rad"), "nan thrust": ("0,0.1,nan", "thrust_n"),
            "thrust 2e6 N on a later row": ("0,0.1,100\n50,0.1,2e6", "thrust_n")}
    for label, (row, field) in rows.items():
        cases.append(Case("controls", "--controls with %s" % label,
                          ["simulate", "--controls", "{dir}/c.csv", "--out", "{dir}/o"], ["error"],
                          setup=lambda d, r=row: write(d, "c.csv", "t_s,alpha_rad,thrust_n\n" + r + "\n"),
                          field=field))
    solution = json.load(open(ctx.baseline))
    for label, (key, value) in {"thrust 2e6 N": ("thrust_n", 2e6), "thrust 1e308 N": ("thrust_n", 1e308),
                                "alpha 2 rad": ("alpha_rad", 2.0)}.items():
        def setup(d, key=key, value=value):
            s = json.loads(json.dumps(solution))
            s["segments"][3][key] = value
            write(d, "s.json", json.dumps(s))
        cases.append(Case("controls", "--controls-from a solution with %s" % label,
                          ["simulate", "--controls-from", "{dir}/s.json", "--out", "{dir}/o"], ["error"],
                          setup=setup, field=key))
        cases.append(Case("controls", "--baseline a solution with %s" % label,
                          ["evaluate", "--policy", ctx.policy, "--baseline", "{dir}/s.json", "--scenarios", "nominal",
                           "--out", "{dir}/o"], ["error"], setup=setup, field=key))
    return cases


def stdout_runner(argv, target):
    """Runs a command whose standard output is /dev/full ("full") or closed ("closed")."""
    def runner(ctx, case, d):
        problems = []
        args = [ctx.binary] + substitute(argv, d, "CANARY")
        if target == "closed":
            args = ["/bin/sh", "-c", 'exec "$0" "$@" >&-'] + args
        with open("/dev/full", "w") as full:
            p = subprocess.run(args, cwd=d, stdout=full, stderr=subprocess.PIPE, preexec_fn=limits(None),
                               timeout=CASE_TIMEOUT_S)
        result = Result(p.returncode, "", p.stderr.decode(errors="replace"), 0)
        outcome = judge(case, result, problems)
        if outcome == "failure" and "standard output" not in result.stderr:
            problems.append("the failure does not name standard output: %r" % result.stderr[-200:])
        return outcome, problems
    return runner


def stdout_cases(ctx):
    cases = []
    commands = {"atmosphere": ["atmosphere"],
                "policy": ["policy", ctx.policy, "--state", "2600", "-0.01", "0.5", "0.3", "0.8"],
                "simulate": ["simulate", "--t-end-s", "10", "--plot-format", "none", "--out", "{dir}/o"]}
    for label, argv in commands.items():
        for target in ("full", "closed"):
            cases.append(Case("stdout", "%s > %s" % (label, "/dev/full" if target == "full" else "a closed stdout"),
                              None, ["failure"], runner=stdout_runner(argv, target)))
    return cases


def message_cases(ctx):
    """What the messages say: named fields, one line, before any work."""
    cases = []
    cases.append(Case("messages", "--only-cases with a newline",
                      ["evaluate", "--policy", ctx.policy, "--only-cases", "1\n2", "--out", "{dir}/o"], ["error"],
                      field="--only-cases"))
    cases.append(Case("messages", "atmosphere --csv a directory",
                      ["atmosphere", "--csv", "{dir}"], ["error"], field="--csv"))
    solution = json.load(open(ctx.baseline))
    for key, value in [("horizon_scale", "x"), ("flare_altitude_m", "x"), ("horizon_scale", -1.0),
                       ("success", "yes"), ("cost", [1])]:
        def setup(d, key=key, value=value):
            s = json.loads(json.dumps(solution))
            s[key] = value
            write(d, "s.json", json.dumps(s))
        if key in ("horizon_scale", "flare_altitude_m"):  # what a warm start reads of the file
            cases.append(Case("messages", "--warm-start with %s = %r" % (key, value),
                              ["optimize", "--warm-start", "{dir}/s.json", "--out", "{dir}/o"], ["error"],
                              setup=setup, field=key))
        cases.append(Case("messages", "--baseline with %s = %r (re-planning)" % (key, value),
                          ["evaluate", "--baseline", "{dir}/s.json", "--contenders", "replanning", "--scenarios",
                           "nominal", "--out", "{dir}/o"], ["error"], setup=setup, field=key))
    bad_baseline = json.loads(json.dumps(solution))
    bad_baseline["segments"][2]["thrust_n"] = -1.0
    head = ('config = "%s/configs/ddpg_landing.toml"\nseeds = [1]\n[budget]\nepisodes = 1\n'
            '[evaluation]\ncases = 1\nbaseline = "{dir}/s.json"\n' % ctx.source)
    cases.append(Case("messages", "sweep with a baseline whose segment is out of bounds",
                      ["sweep", "--spec", "{dir}/s.toml", "--out", "{dir}/sweep"], ["error"],
                      setup=lambda d: (write(d, "s.json", json.dumps(bad_baseline)),
                                       write(d, "s.toml", head.replace("{dir}", d))),
                      check=lambda d, r: "trained before refusing the baseline" if os.path.exists(
                          os.path.join(d, "sweep")) else None, field="thrust_n"))
    if os.geteuid() == 0:
        cases.append(Case("messages", "train --resume of a root's run by an unprivileged user", None, ["error"],
                          runner=unprivileged_resume_runner))
        cases.append(Case("messages", "a config that the user may not read", None, ["error"],
                          runner=unreadable_config_runner))
    return cases


def as_nobody():
    base = limits(None)

    def apply():
        base()
        os.setgid(65534)
        os.setuid(65534)
    return apply


def unprivileged_resume_runner(ctx, case, d):
    first = small_train(ctx, d, ["--episodes", "1"])
    if first.rc != 0:
        return "crash", ["setup training failed: %s" % first.stderr[-300:]]
    os.chmod(d, 0o755)
    before = tree_digest(os.path.join(d, "run"))
    p = subprocess.run([ctx.binary, "--log-level", "warn", "train", "--config", ctx.source + "/configs/ddpg_book.toml",
                        "--run", os.path.join(d, "run"), "--episodes", "2", "--resume", "--plot-format", "none"],
                       cwd="/tmp", capture_output=True, preexec_fn=as_nobody())
    problems = []
    result = Result(p.returncode, p.stdout.decode(errors="replace"), p.stderr.decode(errors="replace"), 0)
    outcome = judge(case, result, problems)
    if "in use" in result.stderr or "lock file" not in result.stderr:
        problems.append("the refusal does not say that the lock file cannot be opened: %r" % result.stderr[-300:])
    if tree_digest(os.path.join(d, "run")) != before:
        problems.append("the run changed")
    return outcome, problems


def unreadable_config_runner(ctx, case, d):
    os.chmod(d, 0o755)
    path = write(d, "secret.toml", "[simulation]\nt_end_s = 10.0\n")
    os.chmod(path, 0o600)
    p = subprocess.run([ctx.binary, "simulate", "--config", path, "--out", "/tmp/titanrl_fuzz_nobody_out"],
                       cwd="/tmp", capture_output=True, preexec_fn=as_nobody())
    problems = []
    result = Result(p.returncode, p.stdout.decode(errors="replace"), p.stderr.decode(errors="replace"), 0)
    outcome = judge(case, result, problems)
    if "--config" not in result.stderr:
        problems.append("the message does not name --config: %r" % result.stderr[-200:])
    return outcome, problems


def sweep_record_cases(ctx):
    """A damaged trial.json is never taken for a finished trial (each case runs a sweep twice:
    the default draws four of the damages)."""
    damages = {"{}": "{}", "null": "null", "[]": "[]", "a string": '"finished"', "not JSON": "{",
               "a partial record": None, "another trial's record": None, "a record with a text number": None}
    if not ctx.full:
        damages = {k: damages[k] for k in ("{}", "null", "a partial record", "another trial's record")}
    return [Case("sweep records", "trial.json holding %s" % label, None, ["run"],
                 runner=lambda ctx, case, d, l=label, t=text: damaged_record_runner(ctx, case, d, l, t))
            for label, text in damages.items()]


def damaged_record_runner(ctx, case, d, label, text):
    spec = ('config = "%s/configs/ddpg_landing.toml"\nseeds = [1]\n[budget]\nepisodes = 1\n'
            '[evaluation]\ncases = 1\nbaseline = "%s"\n' % (ctx.source, ctx.baseline))
    write(d, "s.toml", spec)
    argv = ["--log-level", "warn", "sweep", "--spec", "{dir}/s.toml", "--out", "{dir}/sweep"]
    first = run_binary(ctx, substitute(argv, d, "CANARY"), d)
    if first.rc != 0:
        return "crash", ["setup sweep failed: %s" % first.stderr[-300:]]
    path = os.path.join(d, "sweep/trials/base-seed1/trial.json")
    record = json.load(open(path))
    if text is None:
        if label == "a partial record":
            record.pop("dispersed_success")
        elif label == "another trial's record":
            record["seed"] = 2
        else:
            record["dispersed_success"] = "0.5"
        text = json.dumps(record)
    write(d, "sweep/trials/base-seed1/trial.json", text)
    problems = []
    result = run_binary(ctx, substitute(argv, d, "CANARY"), d)
    outcome = judge(case, result, problems)
    if "done again" not in result.stdout + result.stderr:
        problems.append("the damaged record was not named")
    rows = list(csv.DictReader(open(os.path.join(d, "sweep/trials.csv"))))
    if len(rows) != 1 or rows[0]["status"] != "finished" or rows[0]["dispersed_success"] == "":
        problems.append("trials.csv row: %r" % rows[:1])
    return outcome, problems


def signal_cases(ctx):
    cases = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        cases.append(Case("signals", "train stopped by %s, then resumed" % signal.Signals(sig).name, None, ["run"],
                          runner=lambda ctx, case, d, s=sig: signalled_train_runner(ctx, case, d, s)))
    return cases


def signalled_train_runner(ctx, case, d, sig):
    argv = [ctx.binary, "--log-level", "warn", "train", "--config", ctx.source + "/configs/ddpg_landing.toml",
            "--run", os.path.join(d, "run"), "--plot-format", "none", "--episodes", "400", "--budget-s", "60"]
    victim = subprocess.Popen(argv, cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=limits(None))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        metrics = os.path.join(d, "run/metrics.csv")
        if os.path.exists(metrics) and len(open(metrics).read().splitlines()) >= 3:
            break
        time.sleep(0.05)
    victim.send_signal(sig)
    out, err = victim.communicate(timeout=CASE_TIMEOUT_S)
    problems = []
    outcome = judge(case, Result(victim.returncode, out.decode(), err.decode(), 0), problems)
    if "interrupted" not in out.decode():
        problems.append("the run does not say it was interrupted: %r" % out.decode()[-200:])
    episodes = len(open(os.path.join(d, "run/metrics.csv")).read().splitlines()) - 1
    again = run_binary(ctx, ["--log-level", "warn", "train", "--config", ctx.source + "/configs/ddpg_landing.toml",
                             "--run", os.path.join(d, "run"), "--plot-format", "none",
                             "--episodes", str(episodes + 2), "--resume"], d)
    if again.rc != 0:
        problems.append("the resume fails: %s" % error_lines(again.stderr)[-1:])
    rows = open(os.path.join(d, "run/metrics.csv")).read().splitlines()[1:]
    if [r.split(",")[0] for r in rows] != [str(k) for k in range(1, episodes + 3)]:
        problems.append("metrics.csv after the resume: episodes %s" % [r.split(",")[0] for r in rows])
    return outcome, problems


MPIRUN = ["mpirun", "--mca", "btl", "self,vader", "--mca", "oob_tcp_if_include", "lo", "--oversubscribe",
          "--allow-run-as-root", "-np", "2"]


def mpi_runner(argv, expect_rc, field):
    def runner(ctx, case, d):
        p = subprocess.run(MPIRUN + [ctx.binary] + substitute(argv, d, "CANARY"), cwd=d, capture_output=True,
                           timeout=CASE_TIMEOUT_S)
        err = p.stderr.decode(errors="replace")
        problems = []
        # mpirun's own banner (between lines of dashes) is mpirun's; titanrl's lines are the rest
        ours = [l for l in error_lines(err) if l.startswith("titanrl")]
        if p.returncode != expect_rc:
            problems.append("mpirun exit status %s, expected %d" % (p.returncode, expect_rc))
        if expect_rc != 0 and len(ours) != 1:
            problems.append("%d titanrl lines instead of one: %r" % (len(ours), ours[:4]))
        elif expect_rc != 0 and field not in ours[0]:
            problems.append("the message does not name %s: %r" % (field, ours[0][:200]))
        outcome = {0: "run", 1: "failure", 2: "error"}.get(p.returncode, "crash")
        return outcome, problems
    return runner


def mpi_cases(ctx):
    if shutil.which("mpirun") is None:
        return []
    cases = []
    for label, (argv, field) in {
            "a missing policy": (["evaluate", "--policy", "{dir}/none.pt", "--out", "{dir}/o"], "--policy"),
            "a bad --cases": (["evaluate", "--policy", ctx.policy, "--cases", "-3", "--out", "{dir}/o"],
                              "--cases"),
            "a bad --set": (["evaluate", "--policy", ctx.policy, "--set", "evaluation.seed=-1", "--out", "{dir}/o"],
                            "evaluation.seed"),
            "a sweep file that is not TOML": (["sweep", "--spec", ctx.source + "/README.md", "--out", "{dir}/s"],
                                              "README.md")}.items():
        cases.append(Case("mpi", "mpirun -np 2 evaluate with %s" % label if "sweep" not in label
                          else "mpirun -np 2 " + label, None, ["error"], runner=mpi_runner(argv, 2, field)))
    return cases


PYTHON_CHECKS = {
    "two threads stepping one VectorLanderEnv":
        "v = titanrl.VectorLanderEnv(64); v.reset(seed=1)\n"
        "f = lambda: [v.step(np.tile([0.6, 150.0], (64, 1))) for _ in range(1500)]\n"
        "t = [threading.Thread(target=f) for _ in (0, 1)]; [x.start() for x in t]; [x.join() for x in t]\n",
    "threads stepping and resetting one VectorLanderEnv":
        "v = titanrl.VectorLanderEnv(8); v.reset(seed=1)\n"
        "def s():\n    [v.step(np.tile([0.6, 150.0], (8, 1))) for _ in range(2000)]\n"
        "def r():\n    [v.reset(seed=k) for k in range(500)]\n"
        "t = [threading.Thread(target=g) for g in (s, s, r, r)]; [x.start() for x in t]; [x.join() for x in t]\n",
    "threads stepping their own LanderEnv and one policy":
        "p = titanrl.load_policy(POLICY)\n"
        "def f(k):\n    e = titanrl.LanderEnv('ddpg_landing'); o, _ = e.reset(seed=k)\n"
        "    for _ in range(400):\n        o, r, te, tr, i = e.step(p(o))\n        if te or tr: o, _ = e.reset()\n"
        "t = [threading.Thread(target=f, args=(k,)) for k in range(4)]; [x.start() for x in t]; [x.join() for x in t]\n",
    "an unknown case key": "expect('case key = densty_scale', lambda: titanrl.LanderEnv('ddpg_landing').reset("
                           "options={'case': {'densty_scale': 1.1}}))\n",
    "a case field of the wrong type":
        "for v in ('heavy', None, [1.0], {}, True):\n"
        "    expect('case.mass_kg', lambda: titanrl.LanderEnv('ddpg_landing').reset(options={'case': {'mass_kg': v}}))\n"
        "expect('case.atmosphere_table', lambda: titanrl.LanderEnv('ddpg_landing').reset("
        "options={'case': {'atmosphere_table': 5}}))\n",
    "a policy path with a NUL byte": "expect('NUL', lambda: titanrl.load_policy(POLICY + '\\x00.txt'))\n",
    "a config path with a NUL byte": "expect('NUL', lambda: titanrl.LanderEnv(POLICY + '\\x00.toml'))\n",
    "a path that is not UTF-8": "expect_any(lambda: titanrl.load_policy('x_\\udcff.pt'))\n",
    "simulate with a bad sample interval":
        "for v in (-1.0, float('nan'), float('inf')):\n"
        "    expect('sample_interval_s', lambda: titanrl.simulate(None, {'simulation.t_end_s': 10.0}, "
        "sample_interval_s=v))\n"
        "expect_any(lambda: titanrl.simulate(None, sample_interval_s='x'))\n",
    "non-finite actions":
        "e = titanrl.LanderEnv('ddpg_landing'); e.reset(seed=1)\n"
        "for a, name in (([np.nan, 1.0], 'alpha_rad'), ([0.5, np.inf], 'thrust_n'), ([-np.inf, 0.0], 'alpha_rad')):\n"
        "    expect('action ' + name, lambda: e.step(np.array(a)))\n"
        "v = titanrl.VectorLanderEnv(2); v.reset(seed=1)\n"
        "expect('actions row 1', lambda: v.step(np.array([[0.5, 1.0], [np.nan, 1.0]])))\n",
    "controls out of bounds":
        "expect('alpha_rad', lambda: titanrl.simulate(None, controls=[[0.0, 3.0, 0.0]]))\n"
        "expect('thrust_n', lambda: titanrl.simulate(None, controls=[[0.0, 0.0, 2e6]]))\n"
        "expect('thrust_n', lambda: titanrl.simulate(None, controls=[[0.0, 0.0, np.nan]]))\n",
    # a Python string is written as a TOML string: a newline in it is an escape, never a second key
    "an override holding a newline":
        "expect('simulation.t_end_s', lambda: titanrl.simulate(None, {'simulation.t_end_s': '100\\nvehicle.mass_kg=-5'}))\n"
        "expect('environment.max_steps', lambda: titanrl.LanderEnv('ddpg_landing', "
        "overrides={'environment.max_steps': '3\\n'}))\n",
}

PYTHON_PRELUDE = """
import sys, threading
import numpy as np
import titanrl
POLICY = %r

def expect(text, call):
    try:
        call()
    except ValueError as e:
        if text not in str(e) or "\\n" in str(e):
            sys.exit("the message %%r does not name %%r" %% (str(e), text))
        return
    sys.exit("no ValueError naming %%r" %% text)

def expect_any(call):
    try:
        call()
    except (ValueError, TypeError, UnicodeError):
        return
    sys.exit("accepted")
"""


def python_runner(body):
    def runner(ctx, case, d):
        script = write(d, "check.py", PYTHON_PRELUDE % ctx.policy + body + "print('OK')\n")
        env = dict(os.environ, PYTHONPATH=ctx.python_dir, OMP_NUM_THREADS="1")
        try:
            p = subprocess.run(["/usr/bin/python3", script], cwd=d, capture_output=True, env=env,
                               timeout=CASE_TIMEOUT_S, preexec_fn=limits(None))
        except subprocess.TimeoutExpired:
            return "hang", ["did not finish within %d s (a hang)" % CASE_TIMEOUT_S]
        out, err = p.stdout.decode(errors="replace"), p.stderr.decode(errors="replace")
        if p.returncode < 0:
            return "crash", ["ended with signal %d: %s" % (-p.returncode, err[-300:])]
        if p.returncode != 0 or out.strip() != "OK":
            return "failure", ["exit %d: %s" % (p.returncode, (err or out)[-400:])]
        return "run", []
    return runner


def python_cases(ctx):
    if not os.path.isdir(os.path.join(ctx.python_dir, "titanrl")):
        return []
    return [Case("python", label, None, ["run"], runner=python_runner(body)) for label, body in PYTHON_CHECKS.items()]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--binary", required=True)
    parser.add_argument("--source", required=True)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--only", default="", help="run the classes whose name contains this text")
    parser.add_argument("--full", action="store_true",
                        help="every edge value for every flag and three wrong values per config key "
                             "(about 1,200 inputs, 5 minutes on two cores; the default draws a subset)")
    args = parser.parse_args()

    class Context:
        pass

    ctx = Context()
    ctx.binary = os.path.abspath(args.binary)
    ctx.source = os.path.abspath(args.source)
    ctx.policy = ctx.source + "/models/ddpg_landing/policy.pt"
    ctx.baseline = ctx.source + "/models/optimal_landing/solution.json"
    ctx.full = args.full
    ctx.python_dir = os.path.join(os.path.dirname(ctx.binary), "python")
    ctx.torch = subprocess.run(["/usr/bin/python3", "-c", "import torch"], capture_output=True).returncode == 0

    cases = (injection_cases(ctx) + output_cases(ctx) + crash_cases(ctx) + resource_cases(ctx)
             + flag_value_cases(ctx) + input_file_cases(ctx) + sweep_cases(ctx) + name_cases(ctx)
             + single_file_cases(ctx) + encoding_cases(ctx) + override_cases(ctx) + control_cases(ctx)
             + stdout_cases(ctx) + message_cases(ctx) + sweep_record_cases(ctx) + signal_cases(ctx)
             + mpi_cases(ctx) + python_cases(ctx))
    cases = [c for c in cases if args.only in c.klass]
    start = time.monotonic()
    tally = defaultdict(Counter)
    failures = []
    busy_s = Counter()
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for case, outcome, problems in pool.map(lambda c: run_case(ctx, c), cases):
            tally[case.klass][outcome] += 1
            busy_s[case.klass] += case.wall_s
            if problems:
                failures.append((case, problems))
    print("%-14s %7s %7s %7s %9s %7s %6s %9s %8s" % ("class", "inputs", "run", "error", "failure", "crash", "hang",
                                                     "violated", "case s"))
    bad_by_class = Counter(c.klass for c, _ in failures)
    for klass, counts in tally.items():
        print("%-14s %7d %7d %7d %9d %7d %6d %9d %8.0f" % (klass, sum(counts.values()), counts["run"],
                                                           counts["error"], counts["failure"], counts["crash"],
                                                           counts["hang"], bad_by_class[klass], busy_s[klass]))
    total = sum(sum(c.values()) for c in tally.values())
    print("%d inputs in %.0f s; %d violate a rule" % (total, time.monotonic() - start, len(failures)))
    for case, problems in failures:
        print("VIOLATION [%s] %s: %s" % (case.klass, case.name.replace("\n", "\\n"), "; ".join(problems)))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
