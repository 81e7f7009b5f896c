#!/usr/bin/env python3
"""Hostile-input campaign against the titanrl command line.

Each case runs the built binary in a scratch directory, under a memory limit, and is judged
by the integrity rules of the project:

* the process ends by itself (no signal, no hang) with exit 0 (a correct run), 2 (bad input:
  exactly one error line naming the field, the value and the rule) or 1 (a runtime failure,
  one line);
* nothing is executed from a name (canary files stay absent), nothing allocates past its bound
  (no std::bad_alloc under the memory limit), nothing is torn (no staging directory or
  temporary file left behind, a refused or failed output leaves its target byte-identical);
* the outcome is the one the case expects.

Prints one line per class with the count of inputs and of each outcome, then every violation.
Exit status: 0 when every case holds, 1 otherwise.

    /usr/bin/python3 tests/fuzz/fuzz_cli.py --binary build/titanrl --source .
"""

import argparse
import concurrent.futures
import hashlib
import json
import os
import random
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict

MEMORY_LIMIT_BYTES = 6 << 30
CASE_TIMEOUT_S = 90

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
                 protect=None, stdin=None, runner=None):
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


def leftovers(root):
    bad = []
    for base, dirs, files in os.walk(root):
        for name in dirs + files:
            if re.search(r"\.(partial|old|tmp)-\d+", name) or name.startswith(".titanrl-plot-"):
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
        problems.append("did not finish within %d s" % CASE_TIMEOUT_S)
        return "crash"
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
    if outcome not in case.expect:
        problems.append("outcome %s, expected %s (%s)" % (outcome, "/".join(sorted(case.expect)),
                                                           (error_lines(result.stderr) or [""])[-1][:300]))
    return outcome


def substitute(argv, d, canary):
    return [a.replace("{dir}", d).replace("{canary}", canary) for a in argv]


def run_case(ctx, case):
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
        "optimize": ["optimize", "--config", ctx.source + "/configs/optimal_landing.toml"],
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
                      setup=lambda d: write(d, "atm.csv", "old\n"), protect="atm.csv", fsize_kb=16))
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
    write(d, "run/checkpoint.pt.tmp-%d-0" % dead_pid(), "what a killed run leaves\n")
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
    write(d, "target.partial-%d/report.md" % dead, "half\n")
    write(d, "target.old-%d/report.md" % dead, "old\n")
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


def flag_value_cases(ctx):
    """Every numeric flag of every command with values at and beyond the edges."""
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
                count = "3"
            kind = "INT" if kind == "UINT" else kind
            chosen = values[kind] if ctx.full else rng.sample(values[kind], 5 if command in ("simulate", "land") else 3)
            for value in chosen:
                rest = [a for a in argv]
                if flag in rest:  # replace the base's own value
                    i = rest.index(flag)
                    del rest[i:i + 2]
                n = int(count) if count else 1
                vals = [value] + ["2575"] * (n - 1) if n > 1 else [value]
                cases.append(Case("flag values", "%s %s %r" % (command, flag, value),
                                  ["--log-level", "warn"] + rest + [flag] + vals, ["run", "error", "failure"]))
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
    reference = subprocess.run([ctx.binary, "policy", ctx.policy, "--state", "2600", "-0.01", "0.5", "0.3"],
                               capture_output=True, text=True).stdout

    def same_action(d, result):
        # a flip in bytes that no record covers (alignment padding) leaves the policy intact
        if result.rc == 0 and result.stdout.replace(d + "/p.pt", "P") != reference.replace(ctx.policy, "P"):
            return "a corrupted policy loaded and acts differently: %r" % result.stdout[:200]
        return None

    for label, data in variants.items():
        expect = ["error", "run"] if "1 flipped" in label else ["error"]
        cases.append(Case("input files", "policy %s (policy)" % label,
                          ["policy", "{dir}/p.pt", "--state", "2600", "-0.01", "0.5", "0.3"], expect,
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
            cases.append(Case("config", "%s.%s = %s" % (section, key, w),
                              ["--log-level", "warn", "simulate", "--config", "{dir}/c.toml", "--t-end-s", "3000",
                               "--plot-format", "none", "--out", "{dir}/o"], ["error", "run", "failure"],
                              setup=lambda dd, b=body: write(dd, "c.toml", b)))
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
    ctx.torch = subprocess.run(["/usr/bin/python3", "-c", "import torch"], capture_output=True).returncode == 0

    cases = (injection_cases(ctx) + output_cases(ctx) + crash_cases(ctx) + resource_cases(ctx)
             + flag_value_cases(ctx) + input_file_cases(ctx) + sweep_cases(ctx))
    cases = [c for c in cases if args.only in c.klass]
    start = time.monotonic()
    tally = defaultdict(Counter)
    failures = []
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for case, outcome, problems in pool.map(lambda c: run_case(ctx, c), cases):
            tally[case.klass][outcome] += 1
            if problems:
                failures.append((case, problems))
    print("%-14s %7s %7s %7s %9s %7s %9s" % ("class", "inputs", "run", "error", "failure", "crash", "violated"))
    bad_by_class = Counter(c.klass for c, _ in failures)
    for klass, counts in tally.items():
        print("%-14s %7d %7d %7d %9d %7d %9d" % (klass, sum(counts.values()), counts["run"], counts["error"],
                                                 counts["failure"], counts["crash"], bad_by_class[klass]))
    total = sum(sum(c.values()) for c in tally.values())
    print("%d inputs in %.0f s; %d violate a rule" % (total, time.monotonic() - start, len(failures)))
    for case, problems in failures:
        print("VIOLATION [%s] %s: %s" % (case.klass, case.name.replace("\n", "\\n"), "; ".join(problems)))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
