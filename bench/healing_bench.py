#!/usr/bin/env python3
"""Healing benches of issue 8: calibration, convergence and trend tables.

Driven by bench/calibration.sh, bench/healing_convergence.sh and bench/trends.sh (run those;
`python3 bench/healing_bench.py calibration|convergence|trends [options]` is the same).
Python 3 standard library only.  Each study runs `bcsplan plan` once per case, one run at a
time, into a folder under --out (mesh cache too: BCS_CACHE_DIR defaults to OUT/mesh_cache, so
nothing is written outside --out), reuses a case whose folder holds a complete run of the same
command unless --force, and prints the commands, then the tables.  A failed run is reported with
its error (the run's log is OUT/CASE.log), the other cases still run, and the script exits 1.
"""
import argparse
import csv
import hashlib
import json
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# environment variables that change a run's result: part of the reuse key and printed
MODEL_ENV = ("BCS_FBAR", "BCS_TOL_SCALE", "BCS_DATA_DIR", "BCS_STOP_AFTER_STEPS", "BCS_TIME_ORDER")
WEEK = 168.0
PROG = "bench"


def die(msg, code=2):
    print("%s: error: %s" % (PROG, msg), file=sys.stderr)
    sys.exit(code)


# ---------------------------------------------------------------- formatting

def sci(x, digits=3):
    """1.08e4 style (no '+', no leading zeros in the exponent)."""
    if x is None:
        return None
    if x == 0:
        return "0"
    s = "%.*e" % (digits - 1, x)
    m, e = s.split("e")
    e = int(e)
    if -2 <= e <= 3:
        return "%.*g" % (digits, x)
    return "%se%d" % (m, e)


def fmt(x, f="%.4f", missing="n/r"):
    if x is None:
        return missing
    if isinstance(x, str):
        return x
    if f == "sci":
        return sci(x)
    return f % x


class Table:
    def __init__(self, title, header, md=False):
        self.title, self.header, self.rows, self.md, self.notes = title, header, [], md, []

    def add(self, *cells):
        self.rows.append([str(c) for c in cells])

    def note(self, text):
        self.notes.append(text)

    def show(self):
        print()
        if self.md:
            print("**%s**" % self.title)
            print()
            print("| " + " | ".join(self.header) + " |")
            print("|" + "---|" * len(self.header))
            for r in self.rows:
                print("| " + " | ".join(r) + " |")
            if self.notes:
                print()
                print("  \n".join(self.notes))
            return
        print("== " + self.title)
        w = [len(h) for h in self.header]
        for r in self.rows:
            for i, c in enumerate(r):
                w[i] = max(w[i], len(c))
        line = lambda r: "  ".join(c.ljust(w[i]) for i, c in enumerate(r)).rstrip()
        print(line(self.header))
        print("  ".join("-" * x for x in w))
        for r in self.rows:
            print(line(r))
        for n in self.notes:
            print("  " + n)


# ---------------------------------------------------------------- data files

def data_file(name):
    for d in (os.path.join(ROOT, "data"), os.path.join(ROOT, "..", "shared", "data")):
        p = os.path.join(d, name)
        if os.path.isfile(p):
            return p
    die("data file %s not found in %s/data or ../shared/data" % (name, ROOT))


def read_csv_commented(path):
    with open(path) as f:
        lines = [l for l in f if l.strip() and not l.lstrip().startswith("#")]
    return list(csv.DictReader(lines))


def contraction_targets():
    p = data_file("cavity_contraction_human.csv")
    t = {}
    for r in read_csv_commented(p):
        if float(r["time_h"]) > 0:
            t[float(r["time_h"])] = float(r["volume_fraction"])
    return p, t


def histology_targets():
    p = data_file("porcine_histology.csv")
    t = {}
    for r in read_csv_commented(p):
        if r["time_h"].strip():
            t[float(r["time_h"])] = dict(
                rho=(float(r["rho_mean_cells_per_mm3"]), float(r["rho_sd"])),
                phi=(float(r["phi_mean"]), float(r["phi_sd"])))
    return p, t


def published_values():
    """data/published_model_values.csv: key -> dict(value, unit, time_h, description, source), the
    published model's reference values (rho_centre_peak, jp_wall, jp_cavity)."""
    p = data_file("published_model_values.csv")
    v = {}
    try:
        for r in read_csv_commented(p):
            v[r["key"].strip()] = dict(value=float(r["value"]), unit=r["unit"].strip(), time_h=float(r["time_h"]),
                                       description=r["description"], source=r["source"])
    except (KeyError, ValueError, TypeError, AttributeError) as ex:
        die("data file %s is malformed (%s: %s); expected columns key,value,unit,time_h,description,source"
            % (p, type(ex).__name__, ex))
    for k in ("rho_centre_peak", "jp_wall", "jp_cavity"):
        if k not in v:
            die("data file %s has no row %s" % (p, k))
    return p, v


def rel(p):
    return os.path.relpath(p, ROOT) if p.startswith(ROOT) else p


# ---------------------------------------------------------------- run folders

class Run:
    """A finished run folder: curves.csv, solve.json, report.json, patient.json, mesh.json."""

    def __init__(self, d, meta=None):
        self.dir, self.meta = d, meta or {}
        with open(os.path.join(d, "curves.csv")) as f:
            rd = csv.DictReader(f)
            self.columns = rd.fieldnames or []
            self.rows = []
            for r in rd:
                row = {}
                for k, v in r.items():
                    try:
                        row[k] = float(v)
                    except (TypeError, ValueError):
                        row[k] = None
                self.rows.append(row)
        self.solve = load_json(os.path.join(d, "solve.json"))
        self.report = load_json(os.path.join(d, "report.json"), {})
        self.patient = load_json(os.path.join(d, "patient.json"), {})
        self.mesh = load_json(os.path.join(d, "mesh.json"), {})
        self.t_end = self.rows[-1]["time_h"] if self.rows else 0.0

    def at(self, col, t):
        """Value of a curves.csv column at time t (rows at 168, 384, 672 h and every 168 h are
        exact; otherwise linear interpolation); None when t is past the run's end; 'n/a' when
        the column does not exist."""
        if col not in self.columns:
            return "n/a"
        if t > self.t_end + 1e-9:
            return None
        prev = None
        for r in self.rows:
            if abs(r["time_h"] - t) < 1e-6:
                return r[col]
            if r["time_h"] > t and prev is not None:
                a = (t - prev["time_h"]) / (r["time_h"] - prev["time_h"])
                if r[col] is None or prev[col] is None:
                    return None
                return prev[col] + a * (r[col] - prev[col])
            prev = r
        return None

    def vmin(self):
        c = self.report.get("cavity", {})
        if c.get("volume_fraction_min") is not None:
            return c["volume_fraction_min"], c.get("volume_fraction_min_time_h")
        best = min((r for r in self.rows if r["time_h"] > 0), key=lambda r: r["cavity_volume_fraction"])
        return best["cavity_volume_fraction"], best["time_h"]

    def surface(self, which):
        """(dent depth mm, nipple displacement mm, time h) from report.json surface.week4|last."""
        s = (self.report.get("surface") or {}).get(which)
        if not s:
            return None, None, None
        return (s.get("max_inward_displacement_mm"), s.get("nipple_displacement_magnitude_mm"),
                s.get("time_h"))


def load_json(p, default=None):
    try:
        with open(p) as f:
            return json.load(f)
    except (OSError, ValueError):
        if default is not None:
            return default
        raise


def find_binary():
    b = os.environ.get("BCSPLAN")
    cands = [b, os.path.join(ROOT, b)] if b else [os.path.join(ROOT, "build", "pipeline", "bcsplan")]
    for c in cands:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return os.path.abspath(c)
    die("bcsplan not found (%s). Build it, e.g. `cmake -S . -B build-bench -DCMAKE_BUILD_TYPE=Release && "
        "cmake --build build-bench -j2 --target bcsplan`, and set BCSPLAN=build-bench/pipeline/bcsplan"
        % (("BCSPLAN=" + b) if b else "default " + cands[0]))


class Runner:
    def __init__(self, out, force):
        out = os.path.abspath(out)
        if out in ("/", os.path.expanduser("~"), ROOT):
            die("refusing --out %s: give a folder of its own" % out)
        self.out, self.force = out, force
        self.binary = find_binary()
        os.makedirs(out, exist_ok=True)
        self.cache = os.environ.get("BCS_CACHE_DIR") or os.path.join(out, "mesh_cache")
        self.failed = []
        self.commands = []
        print("bcsplan: %s" % self.binary)
        print("output:  %s (mesh cache %s)" % (out, self.cache))

    def command(self, d, plan_args, env):
        e = dict(env)
        e["BCS_CACHE_DIR"] = self.cache
        return " ".join("%s=%s" % (k, shlex.quote(v)) for k, v in sorted(e.items())) + " " + \
            " ".join(shlex.quote(a) for a in [self.binary, "plan", "--out", d] + plan_args)

    def run(self, name, plan_args, env_over=None):
        """Runs (or reuses) one case; returns a Run or None (failed)."""
        d = os.path.join(self.out, name)
        env = {k: os.environ[k] for k in MODEL_ENV if k in os.environ}
        env.update(env_over or {})
        key = {"plan_args": plan_args, "env": env}
        metap = os.path.join(d, "bench_run.json")
        if not self.force and os.path.isfile(metap):
            meta = load_json(metap, {})
            ok = meta.get("key") == key
            try:
                s = load_json(os.path.join(d, "solve.json"))
                ok = ok and s.get("status") == "complete" and os.path.isfile(os.path.join(d, "report.json"))
                if ok:
                    r = Run(d, meta)
                    print("reuse %-28s %s" % (name, meta.get("command", "?")))
                    self.commands.append(meta.get("command", "?"))
                    return r
            except (OSError, ValueError, KeyError, IndexError):
                pass
        cmd = self.command(d, plan_args, env)
        log = os.path.join(self.out, name + ".log")
        print("run   %-28s %s  > %s 2>&1" % (name, cmd, log), flush=True)
        self.commands.append(cmd)
        if os.path.isdir(d):
            shutil.rmtree(d)
        full = dict(os.environ)
        full.update(env)
        full["BCS_CACHE_DIR"] = self.cache
        t0 = time.monotonic()
        with open(log, "w") as lf:
            p = subprocess.Popen([self.binary, "plan", "--out", d] + plan_args, env=full, stdout=lf,
                                 stderr=subprocess.STDOUT)
            _, status, ru = os.wait4(p.pid, 0)  # this child's own rusage: peak RSS, CPU
            p.returncode = os.waitstatus_to_exitcode(status)
        wall = time.monotonic() - t0
        cpu = ru.ru_utime + ru.ru_stime
        peak_mb = ru.ru_maxrss / 1024.0  # Linux: KiB
        try:
            load1 = os.getloadavg()[0]
        except OSError:
            load1 = None
        problem = None
        if p.returncode != 0:
            problem = "bcsplan exited with status %d" % p.returncode
        else:
            try:
                s = load_json(os.path.join(d, "solve.json"))
                if s.get("status") != "complete":
                    problem = "solve status '%s' (reached %s of %s h)" % (s.get("status"), s.get("t_reached_h"),
                                                                       s.get("until_h"))
                elif not os.path.isfile(os.path.join(d, "report.json")):
                    problem = "no report.json"
            except (OSError, ValueError) as ex:
                problem = "no readable solve.json (%s)" % ex
        if problem:
            with open(log) as lf:
                lines = lf.read().splitlines()
            err = [l for l in lines if "error" in l.lower()]
            tail = lines[-12:]
            show = err + [l for l in tail if l not in err]
            print("%s: error: case %s FAILED after %.1f s: %s; the run said:" % (PROG, name, wall, problem),
                  file=sys.stderr)
            for l in show[-20:]:
                print("    " + l, file=sys.stderr)
            print("    (full log: %s)" % log, file=sys.stderr)
            self.failed.append(name)
            return None
        meta = {"key": key, "command": cmd, "plan_wall_s": wall, "plan_cpu_s": cpu, "peak_rss_mb": peak_mb,
                "load1_at_end": load1, "nproc": os.cpu_count(), "finished": time.strftime("%Y-%m-%d %H:%M:%S")}
        with open(metap, "w") as f:
            json.dump(meta, f, indent=1)
        print("      done in %.1f s" % wall, flush=True)
        return Run(d, meta)

    def finish(self):
        if self.failed:
            print("\n%s: error: %d case(s) failed: %s (logs in %s)" % (PROG, len(self.failed), " ".join(self.failed),
                                                                   self.out), file=sys.stderr)
            sys.exit(1)


def split_passthrough(argv):
    if "--" in argv:
        i = argv.index("--")
        return argv[:i], argv[i + 1:]
    return argv, []


def tag(s):
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", s).strip("_")


def opts_tag(extra):
    return ("_" + hashlib.sha1(json.dumps(extra).encode()).hexdigest()[:8]) if extra else ""


def hstr(h):
    return "%g" % h


def cost_rows(tb, runs):
    """Solver cost rows (solve.json) for a list of Runs (None = failed)."""
    def col(fn):
        return [("FAILED" if r is None else fn(r)) for r in runs]

    def rej(r):
        s = r.solve
        why = ", ".join("%s %d" % kv for kv in (s.get("cuts_by_reason") or {}).items() if kv[1])
        return "%d%s" % (s.get("rejected_steps", 0), (" (%s)" % why) if why else "")

    g = lambda k, f="%d": (lambda r: fmt(r.solve.get(k), f, "n/a"))
    tb.add("fidelity, nodes / elements", *col(lambda r: "%s, %s / %s" % (r.solve.get("fidelity"), r.solve.get("nnodes"),
                                                                      r.solve.get("nelem"))))
    tb.add("F-bar", *col(lambda r: "on" if r.solve.get("fbar") else "off"))
    tb.add("solve wall s", *col(g("wall_s", "%.1f")))
    tb.add("plan wall s (bench)", *col(lambda r: fmt(r.meta.get("plan_wall_s"), "%.1f", "n/a")))
    tb.add("steps", *col(g("steps")))
    tb.add("rejected steps (by reason)", *col(rej))
    tb.add("Newton iterations", *col(g("newton_iterations")))
    tb.add("stagger iterations", *col(g("stagger_iterations")))
    tb.add("factorizations", *col(g("factorizations")))
    tb.add("local update s", *col(g("wall_s_local_update", "%.1f")))
    tb.add("transport s", *col(g("wall_s_transport", "%.1f")))
    tb.add("mechanics s", *col(g("wall_s_mechanics", "%.1f")))

    def other(r):
        s = r.solve
        parts = [s.get(k) for k in ("wall_s", "wall_s_local_update", "wall_s_transport", "wall_s_mechanics")]
        return "n/a" if None in parts else "%.1f" % (parts[0] - sum(parts[1:]))
    tb.add("other s (wall - stages)", *col(other))


# ---------------------------------------------------------------- calibration

def cmd_calibration(argv):
    global PROG
    PROG = "bench/calibration.sh"
    argv, extra = split_passthrough(argv)
    ap = argparse.ArgumentParser(prog=PROG, description=(
        "Reference patient with each parameter set, next to the published calibration: V/V0 at 168/384/672 h "
        "(cavity_contraction_human.csv), centre rho/phi at 1/4/16 weeks (porcine_histology.csv, mean +- SD), "
        "centre-rho peak and its time, J^p at the cavity wall at 1 week and the mean J^p in the cavity at 4 weeks "
        "(published_model_values.csv), solver cost. Options after -- go to every `bcsplan plan`."))
    ap.add_argument("--fidelity", default="standard", help="mesh level (default standard)")
    ap.add_argument("--until", type=float, default=2688, help="end time, h (default 2688 = 16 weeks)")
    ap.add_argument("--sets", default="harbin2023 harbin2025 cbm2023-code",
                    help='parameter sets (names or files), default "harbin2023 harbin2025 cbm2023-code"')
    ap.add_argument("--out", default="/tmp/bcs_calibration", help="work folder (default /tmp/bcs_calibration)")
    ap.add_argument("--force", action="store_true", help="rerun cases even when --out holds them")
    ap.add_argument("--md", action="store_true", help="print Markdown tables (for the README)")
    a = ap.parse_args(argv)
    sets = a.sets.split()
    if not sets:
        die("--sets is empty")
    R = Runner(a.out, a.force)
    runs, names = [], []
    for s in sets:
        nm = tag(os.path.splitext(os.path.basename(s))[0]) if os.sep in s or s.endswith(".json") else tag(s)
        names.append(nm)
        args = ["--params", os.path.abspath(s) if os.path.isfile(s) else s, "--fidelity", a.fidelity,
                "--until", hstr(a.until)] + extra
        runs.append(R.run("%s_%s_%sh%s" % (nm, tag(a.fidelity), hstr(a.until), opts_tag(extra)), args))
    tpath, T = contraction_targets()
    hpath, H = histology_targets()
    ppath, PV = published_values()
    nr = "n/r = not reached (runs end at %s h)" % hstr(a.until)
    md = a.md

    def percol(fn):
        return [("FAILED" if r is None else fn(r)) for r in runs]

    # V/V0
    tb = Table("Cavity volume V/V0, reference patient, fidelity %s (target: %s; in brackets: difference in points "
               "= 100 x (V/V0 - target))" % (a.fidelity, rel(tpath)), ["time", "published"] + names, md)
    for t in sorted(T):
        def cell(r, t=t):
            v = r.at("cavity_volume_fraction", t)
            return fmt(v) if v is None else "%.4f (%+.1f)" % (v, 100 * (v - T[t]))
        tb.add("%g h" % t, "%.4f" % T[t], *percol(cell))
    tb.add("minimum", "-", *percol(lambda r: "%.4f at %g h" % r.vmin()))
    for r, n in zip(runs, names):
        if r is None:
            continue
        miss = ["%g h %+.1f" % (t, 100 * (r.at("cavity_volume_fraction", t) - T[t])) for t in sorted(T)
                if r.at("cavity_volume_fraction", t) is not None
                and abs(r.at("cavity_volume_fraction", t) - T[t]) > 0.03]
        tb.note("%s: misses by more than 3 points: %s" % (n, ", ".join(miss) if miss else "none (of the times reached)"))
    tb.note(nr)
    done = [(n, r) for n, r in zip(names, runs) if r is not None]
    for i, (n1, r1) in enumerate(done):
        for n2, r2 in done[i + 1:]:
            if r1.rows == r2.rows and r1.report.get("model", {}).get("hash") != r2.report.get("model", {}).get("hash"):
                tb.note("%s and %s differ in parameters but give identical curves.csv: the difference has no "
                        "effect in this binary" % (n1, n2))
    tb.show()

    # histology
    tb = Table("Cavity centre rho (cells/mm^3) and phi against the porcine histology (%s, mean +- SD; 'in' = within "
               "one SD, 'out' = not)" % rel(hpath), ["quantity", "histology"] + names, md)
    for q, unit_fmt in (("rho", "sci"), ("phi", "%.3f")):
        for t in sorted(H):
            m, sd = H[t][q]
            def cell(r, t=t, m=m, sd=sd):
                v = r.at(q + "_centre", t)
                if v is None or v == "n/a":
                    return fmt(v)
                return "%s %s" % (fmt(v, unit_fmt), "in" if abs(v - m) <= sd else "out")
            tb.add("%s %d wk" % (q, t / WEEK), "%s +- %s" % (fmt(m, unit_fmt), fmt(sd, unit_fmt)), *percol(cell))
    tb.note("week 1 has SD 0 (no cells, no collagen at the centre): 'in' there only for exactly 0")
    tb.note(nr)
    tb.show()

    # peak
    pk = PV["rho_centre_peak"]
    tb = Table("Cavity-centre rho peak (published model: %s %s at about %g weeks; %s)"
               % (sci(pk["value"]), pk["unit"], pk["time_h"] / WEEK, rel(ppath)), ["quantity", "published"] + names, md)

    def peak(r):
        v, t = r.solve.get("rho_centre_peak"), r.solve.get("rho_centre_peak_time_h")
        if v is None:
            best = max(r.rows, key=lambda x: x["rho_centre"])
            v, t = best["rho_centre"], best["time_h"]
        return v, t
    tb.add("peak rho, %s" % pk["unit"], sci(pk["value"]),
           *percol(lambda r: "%s (%.0f %%)" % (sci(peak(r)[0]), 100 * peak(r)[0] / pk["value"])))
    tb.add("peak time", "~%g wk" % (pk["time_h"] / WEEK), *percol(lambda r: "%.2f wk (%g h%s)" % (
        peak(r)[1] / WEEK, peak(r)[1], ", rising" if abs(peak(r)[1] - r.t_end) < 1e-6 else "")))
    tb.note("rising = the peak is the run's last value: rho is still rising at the end (%s h)" % hstr(a.until))
    tb.show()

    # J^p
    jw, jc = PV["jp_wall"], PV["jp_cavity"]
    tb = Table("Permanent volume change J^p (published model: %g at the cavity wall at %g week%s, %g in the cavity "
               "at %g weeks; %s)" % (jw["value"], jw["time_h"] / WEEK, "" if jw["time_h"] == WEEK else "s", jc["value"],
                                     jc["time_h"] / WEEK, rel(ppath)), ["quantity", "published"] + names, md)
    tb.add("J^p wall mean, %g wk (jp_wall_mean)" % (jw["time_h"] / WEEK), "%g" % jw["value"],
           *percol(lambda r: fmt(r.at("jp_wall_mean", jw["time_h"]), "%.3f")))
    tb.add("J^p cavity mean, %g wk (jp_cavity_mean)" % (jc["time_h"] / WEEK), "%g" % jc["value"],
           *percol(lambda r: fmt(r.at("jp_cavity_mean", jc["time_h"]), "%.3f")))
    tb.add("J^p cavity mean, 1 wk (jp_cavity_mean)", "-", *percol(lambda r: fmt(r.at("jp_cavity_mean", WEEK), "%.3f")))
    tb.note("n/a = curves.csv has no such column; " + nr)
    tb.show()

    tb = Table("Solver cost (solve.json; plan wall = whole plan, measured by the bench, mesh from the cache after "
               "the first run)", ["quantity"] + names, md)
    cost_rows(tb, runs)
    tb.show()
    R.finish()


# ---------------------------------------------------------------- convergence

def richardson(hs, fs, assumed=None, lo=0.5, hi=4.0):
    """Richardson estimate from levels (h descending).  Returns (estimate, p, note)."""
    pts = [(h, f) for h, f in zip(hs, fs) if h is not None and isinstance(f, float)]
    if len(pts) < 2:
        return None, None, "fewer than two mesh levels"
    pts.sort(key=lambda x: -x[0])
    if len(pts) == 2:
        (h2, f2), (h3, f3) = pts
        p = assumed if assumed else 1.0
        return f3 + (f3 - f2) * h3 ** p / (h2 ** p - h3 ** p), p, "two levels: p = %g assumed" % p
    (h1, f1), (h2, f2), (h3, f3) = pts[-3:]
    e1, e2 = f1 - f2, f2 - f3
    scale = max(abs(f1), abs(f2), abs(f3), 1e-300)
    if abs(e1) <= 1e-9 * scale and abs(e2) <= 1e-9 * scale:
        return f3, None, "levels agree"
    if e1 * e2 <= 0:
        return None, None, "NOT MONOTONE (c-s %+.3g, s-f %+.3g): no extrapolation" % (e1, e2)
    R = e1 / e2

    def ratio(p):
        return (h1 ** p - h2 ** p) / (h2 ** p - h3 ** p)
    p_est = None
    a, b = 1e-3, 12.0
    if ratio(a) <= R <= ratio(b):
        for _ in range(200):
            m = 0.5 * (a + b)
            if ratio(m) < R:
                a = m
            else:
                b = m
        p_est = 0.5 * (a + b)
    if assumed:
        p, note = assumed, "p = %g assumed (3-level estimate %s)" % (assumed, "%.2f" % p_est if p_est else "none")
    elif p_est is not None and lo <= p_est <= hi:
        p, note = p_est, "p = %.2f estimated from 3 levels" % p_est
    else:
        p = 1.0
        note = "3-level p %s outside [%g, %g]: p = 1 assumed" % ("%.2f" % p_est if p_est else "(none)", lo, hi)
    return f3 + (f3 - f2) * h3 ** p / (h2 ** p - h3 ** p), p, note


def case_env(c):
    """The environment of a case FIDELITY[-bdf2][-tolS]: BCS_TOL_SCALE, and BCS_TIME_ORDER=2 for -bdf2."""
    fid, tol = parse_case(c)
    env = {"BCS_TOL_SCALE": "%g" % tol}
    if re.search(r"-bdf2(?:-tol|$)", c):
        env["BCS_TIME_ORDER"] = "2"
    return env


def parse_case(c):
    m = re.match(r"^(.+?)(?:-bdf2)?(?:-tol([0-9.eE+-]+))?$", c)
    fid, tol = m.group(1), m.group(2)
    try:
        tolv = float(tol) if tol else 1.0
    except ValueError:
        die("case '%s': tolerance scale '%s' is not a number (use e.g. standard-tol0.5)" % (c, tol))
    if tolv <= 0:
        die("case '%s': tolerance scale must be > 0" % c)
    return fid, tolv


def cmd_convergence(argv):
    global PROG
    PROG = "bench/healing_convergence.sh"
    argv, extra = split_passthrough(argv)
    default_cases = "coarse standard fine standard-p2 coarse-tol0.5 coarse-tol0.25 standard-tol0.5 standard-tol0.25"
    ap = argparse.ArgumentParser(prog=PROG, description=(
        "Convergence of the reference patient under a parameter set (default harbin2023): mesh refinement "
        "(coarse, standard, fine, standard-p2 = tet10) and time-step tolerance refinement (BCS_TOL_SCALE), "
        "V/V0 at 168/384/672/2688 h, centre rho/phi at 4 and 16 weeks, a Richardson estimate from the mesh "
        "sequence, the standard level's error, and the cavity-wall boundary-layer check. "
        "Options after -- go to every `bcsplan plan`."))
    ap.add_argument("--until", type=float, default=2688, help="end time, h (default 2688)")
    ap.add_argument("--out", default="/tmp/bcs_convergence", help="work folder (default /tmp/bcs_convergence)")
    ap.add_argument("--cases", default=default_cases,
                    help='cases FIDELITY[-tolS] (S = BCS_TOL_SCALE), default "%s"' % default_cases)
    ap.add_argument("--params", default="harbin2023", help="parameter set (default harbin2023)")
    ap.add_argument("--order", type=float, default=None,
                    help="assume this convergence order p in h (default: estimate it from three levels)")
    ap.add_argument("--force", action="store_true", help="rerun cases even when --out holds them")
    ap.add_argument("--md", action="store_true", help="print Markdown tables (for the README)")
    a = ap.parse_args(argv)
    cases = a.cases.split()
    if not cases:
        die("--cases is empty")
    R = Runner(a.out, a.force)
    if "BCS_TOL_SCALE" in os.environ:
        print("note: BCS_TOL_SCALE=%s in the environment is replaced by each case's scale" % os.environ["BCS_TOL_SCALE"])
    runs = {}
    for c in cases:
        fid, tol = parse_case(c)
        args = ["--params", a.params, "--fidelity", fid, "--until", hstr(a.until)] + extra
        runs[c] = (fid, tol, R.run("%s_%s_%sh%s" % (tag(a.params), tag(c), hstr(a.until), opts_tag(extra)), args,
                                   {"BCS_TOL_SCALE": "%g" % tol}))
    md = a.md
    nr = "n/r = not reached (runs end at %s h)" % hstr(a.until)
    times = [168.0, 384.0, 672.0, 2688.0]
    quants = [("V/V0 %g h" % t, "cavity_volume_fraction", t, "%.4f", "pts") for t in times] + \
             [("rho %d wk" % w, "rho_centre", w * WEEK, "sci", "rel") for w in (4, 16)] + \
             [("phi %d wk" % w, "phi_centre", w * WEEK, "%.3f", "rel") for w in (4, 16)]

    tb = Table("Cases (%s; tolerance = BCS_TOL_SCALE)" % a.params,
               ["case", "fidelity", "tol", "nodes", "elements", "h_cav mm", "F-bar", "steps", "rejected", "Newton",
                "wall s"], md)
    for c in cases:
        fid, tol, r = runs[c]
        if r is None:
            tb.add(c, fid, "%g" % tol, *(["FAILED"] + [""] * 7))
            continue
        s = r.solve
        tb.add(c, fid, "%g" % tol, s.get("nnodes"), s.get("nelem"), fmt(r.mesh.get("h_cavity_mm"), "%.2f", "n/a"),
               "on" if s.get("fbar") else "off", s.get("steps"), s.get("rejected_steps"), s.get("newton_iterations"),
               fmt(s.get("wall_s"), "%.1f", "n/a"))
    tb.show()

    tb = Table("V/V0 of the cavity and centre rho (cells/mm^3), phi", ["case"] + [q[0] for q in quants], md)
    for c in cases:
        r = runs[c][2]
        if r is None:
            tb.add(c, *(["FAILED"] * len(quants)))
            continue
        tb.add(c, *[fmt(r.at(col, t), f) for _, col, t, f, _ in quants])
    tb.note(nr)
    tb.show()

    def get(fid, tol, col, t):
        for c in cases:
            f2, t2, r = runs[c]
            if f2 == fid and abs(t2 - tol) < 1e-12 and r is not None:
                v = r.at(col, t)
                return v if isinstance(v, float) else None
        return None

    def hcav(fid):
        for c in cases:
            f2, t2, r = runs[c]
            if f2 == fid and r is not None and r.mesh.get("h_cavity_mm"):
                return r.mesh["h_cavity_mm"]
        return None
    levels = [l for l in ("coarse", "standard", "fine") if hcav(l) is not None]
    hs = [hcav(l) for l in levels]

    def dfmt(d, kind, ref):
        if d is None:
            return "n/a"
        if kind == "pts":
            return "%+.2f pts" % (100 * d)
        return "%+.1f %%" % (100 * d / ref) if ref else "%+.3g" % d

    tb = Table("Converged-value estimate (Richardson in h = cavity element size, mesh levels at tolerance x1: %s); "
               "errors: V/V0 in points, rho and phi in %% of the estimate" % (
                   ", ".join("%s %.2f mm" % (l, h) for l, h in zip(levels, hs)) or "none"),
               ["quantity", "coarse", "standard", "fine", "estimate", "standard err", "tet10 (standard-p2) - est",
                "time err coarse (x1, x0.5 vs x0.25)", "time err standard (x1, x0.5 vs x0.25)", "order / note"], md)
    for lab, col, t, f, kind in quants:
        vals = [get(l, 1.0, col, t) for l in ("coarse", "standard", "fine")]
        if all(v is None for v in vals):
            tb.add(lab, *(["n/r"] * 3 + ["n/a"] * 5 + ["not reached"]))
            continue
        est, p, note = richardson([hcav(l) for l in ("coarse", "standard", "fine")], vals, a.order)
        std = vals[1]
        ref = est
        if est is None and vals[2] is not None:
            note += "; errors against fine"
            ref = vals[2]
        p2 = get("standard-p2", 1.0, col, t)

        def terr(fid):
            x1, x2, x4 = get(fid, 1.0, col, t), get(fid, 0.5, col, t), get(fid, 0.25, col, t)
            if x4 is None or (x1 is None and x2 is None):
                return "n/a"
            out = "%s, %s" % (dfmt(None if x1 is None else x1 - x4, kind, x4), dfmt(None if x2 is None else x2 - x4, kind, x4))
            if x1 is not None and x2 is not None and (x1 - x2) * (x2 - x4) < 0:
                out += " (not monotone)"
            return out
        tb.add(lab, *[fmt(v, f) for v in vals], fmt(est, f, "n/a"),
               dfmt(None if std is None or ref is None else std - ref, kind, ref),
               dfmt(None if p2 is None or ref is None else p2 - ref, kind, ref),
               terr("coarse"), terr("standard"), note)
    tb.note("estimate = f_3 + (f_3 - f_2) h_3^p / (h_2^p - h_3^p) over the two finest levels 2, 3; the 3-level order p solves "
            "(f_c - f_s)/(f_s - f_f) = (h_c^p - h_s^p)/(h_s^p - h_f^p) and is used when in [0.5, 4]; "
            "time err = value at tolerance scale x1 (x0.5) minus value at x0.25" +
            (" (overridden: --order %g)" % a.order if a.order else ""))
    tb.show()

    # boundary layer: mesh sensitivity at 168 h against the later times
    print()
    vv = {t: [get(l, 1.0, "cavity_volume_fraction", t) for l in ("coarse", "standard", "fine")] for t in times}

    def change(t):
        """(|change| of V/V0 between the two finest levels, that change / (1 - V/V0 finer), label)"""
        c, s_, fn = vv[t]
        for x, y, lab in ((s_, fn, "standard-fine"), (c, s_, "coarse-standard")):
            if x is not None and y is not None:
                return abs(x - y), (abs(x - y) / (1 - y) if 1 - y > 1e-12 else None), lab
        return None, None, None
    parts = []
    for t in times:
        c, s_, fn = vv[t]
        if c is None and s_ is None and fn is None:
            continue
        d1 = "%+.2f" % (100 * (c - s_)) if c is not None and s_ is not None else "n/a"
        d2 = "%+.2f" % (100 * (s_ - fn)) if s_ is not None and fn is not None else "n/a"
        parts.append("%g h: coarse-standard %s, standard-fine %s pts" % (t, d1, d2))
    print("boundary layer: mesh change of V/V0 (tolerance x1): " + ("; ".join(parts) if parts else "no mesh levels"))
    c0, r0, lab0 = change(168.0)
    later = [(t,) + change(t) for t in times[1:] if change(t)[2] == lab0 and lab0]
    if c0 is None:
        print("boundary layer: 168 h not available on two mesh levels: n/a")
    elif not later:
        print("boundary layer: later times (384/672/2688 h) not reached: no comparison (168 h %s change %.2f pts, "
              "%s of the contraction 1 - V/V0)" % (lab0, 100 * c0, "%.1f %%" % (100 * r0) if r0 is not None else "n/a"))
    else:
        mx = max(x[1] for x in later)
        mr = max((x[2] for x in later if x[2] is not None), default=None)
        verdict = ("STILL MATTERS: the 1-week value is the most mesh-sensitive (> 1.5x the later change)"
                   if c0 > 1.5 * mx else
                   "does not dominate: the 1-week value is not more mesh-sensitive (<= 1.5x) than the later ones")
        print("boundary layer: %s change at 168 h %.2f pts (%s of the contraction 1 - V/V0) vs at most %.2f pts "
              "(%s) at %s h -> %s" % (lab0, 100 * c0, "%.1f %%" % (100 * r0) if r0 is not None else "n/a", 100 * mx,
                                      "%.1f %%" % (100 * mr) if mr is not None else "n/a",
                                      "/".join("%g" % x[0] for x in later), verdict))
    R.finish()


# ---------------------------------------------------------------- trends

def cmd_trends(argv):
    global PROG
    PROG = "bench/trends.sh"
    argv, extra = split_passthrough(argv)
    ap = argparse.ArgumentParser(prog=PROG, description=(
        "Trends of the reference patient: CBVP 1.0 / 4.5 / 8.7 % (same location) and fibroglandular 15 / 50 / 85 % "
        "(CBVP 8.7): V/V0 at 168/384/672/2688 h, minimum V/V0, dent depth and nipple displacement (report.json), "
        "and which expected trends hold. Options after -- go to every `bcsplan plan`."))
    ap.add_argument("--fidelity", default="standard", help="mesh level (default standard)")
    ap.add_argument("--until", type=float, default=2688, help="end time, h (default 2688)")
    ap.add_argument("--params", default="harbin2023", help="parameter set (default harbin2023)")
    ap.add_argument("--out", default="/tmp/bcs_trends", help="work folder (default /tmp/bcs_trends)")
    ap.add_argument("--force", action="store_true", help="rerun cases even when --out holds them")
    ap.add_argument("--md", action="store_true", help="print Markdown tables (for the README)")
    a = ap.parse_args(argv)
    R = Runner(a.out, a.force)
    # CBVP 8.7 = the reference patient itself (MODEL.md section 2: CBVP 8.72 %, radius 30.21 mm)
    cases = [("CBVP 1.0 %", "cbvp1.0", ["--cbvp", "1.0"]), ("CBVP 4.5 %", "cbvp4.5", ["--cbvp", "4.5"]),
             ("CBVP 8.7 % (reference)", "reference", []),
             ("fibro 15 %", "fibro15", ["--fibroglandular", "15"]), ("fibro 50 %", "fibro50", ["--fibroglandular", "50"]),
             ("fibro 85 %", "fibro85", ["--fibroglandular", "85"])]
    runs = {}
    for lab, slug, pa in cases:
        nm = "%s_%s_%s_%sh%s" % (tag(a.params), slug, tag(a.fidelity), hstr(a.until), opts_tag(extra))
        args = ["--params", a.params, "--fidelity", a.fidelity, "--until", hstr(a.until)] + pa + extra
        runs[lab] = R.run(nm, args)
    md = a.md
    times = [168.0, 384.0, 672.0, 2688.0]
    tb = Table("Contraction, %s, fidelity %s" % (a.params, a.fidelity),
               ["case", "CBVP %", "fibro %", "E kPa", "centre mm"] + ["V/V0 %g h" % t for t in times] +
               ["min V/V0 (time)"], md)
    for lab, _, _ in cases:
        r = runs[lab]
        if r is None:
            tb.add(lab, *(["FAILED"] + [""] * 9))
            continue
        p = r.report.get("patient") or r.patient
        cen = p.get("centre_mm")
        tb.add(lab, fmt(p.get("cbvp_pct"), "%.2f", "n/a"), fmt(100 * p["fibro_frac"] if p.get("fibro_frac") is not None
                                                                else None, "%.0f", "n/a"),
               fmt(p.get("E_kPa"), "%.1f", "n/a"), "(%s)" % ", ".join("%.1f" % x for x in cen) if cen else "n/a",
               *[fmt(r.at("cavity_volume_fraction", t)) for t in times],
               "%.4f (%g h%s)" % (r.vmin() + (", end" if abs(r.vmin()[1] - r.t_end) < 1e-6 else "",)))
    tb.note("n/r = not reached (runs end at %s h); end = the minimum is the last value (still contracting)"
            % hstr(a.until))
    tb.show()

    tb = Table("Skin surface (report.json, against the intact breast): dent depth = max inward skin displacement, "
               "nipple = nipple displacement magnitude", ["case", "dent mm 4 wk", "dent mm end", "nipple mm 4 wk",
                                                          "nipple mm end", "end h"], md)
    for lab, _, _ in cases:
        r = runs[lab]
        if r is None:
            tb.add(lab, "FAILED", "", "", "", "")
            continue
        d4, n4, _ = r.surface("week4")
        de, ne, te = r.surface("last")
        tb.add(lab, fmt(d4, "%.2f"), fmt(de, "%.2f", "n/a"), fmt(n4, "%.2f"), fmt(ne, "%.2f", "n/a"),
               fmt(te, "%g", "n/a"))
    tb.show()

    # trends
    print()
    print("== Expected trends (from real runs above)")

    def check(text, labels, xs_lab, getter, increasing):
        vals = []
        for l in labels:
            r = runs[l]
            v = None if r is None else getter(r)
            vals.append(v if isinstance(v, (int, float)) else None)
        nums = ", ".join("%s: %s" % (x, "n/r" if v is None else "%.4g" % v) for x, v in zip(xs_lab, vals))
        if all(v is None for v in vals):
            verdict, nums = "NOT EVALUATED", "not reached: the runs end at %s h" % hstr(a.until)
        elif any(v is None for v in vals):
            verdict = "NOT EVALUATED"
            nums += "; no value for " + ", ".join(x for x, v in zip(xs_lab, vals) if v is None)
        else:
            ok = all((b > c) if increasing else (b < c) for c, b in zip(vals, vals[1:]))
            verdict = "HOLDS" if ok else "DOES NOT HOLD"
        print("  %-14s %s  [%s]" % (verdict, text, nums))
    cb = ["CBVP 1.0 %", "CBVP 4.5 %", "CBVP 8.7 % (reference)"]
    cbx = ["1.0 %", "4.5 %", "8.7 %"]
    fb = ["fibro 15 %", "fibro 50 %", "fibro 85 %"]
    fbx = ["15 %", "50 %", "85 %"]
    V = lambda t: (lambda r: r.at("cavity_volume_fraction", t))
    print("  larger CBVP contracts more slowly at first and further by 4 weeks:")
    check("V/V0 at 168 h increases with CBVP", cb, cbx, V(168.0), True)
    check("V/V0 at 672 h decreases with CBVP", cb, cbx, V(672.0), False)
    print("  softer breasts (lower fibroglandular %) contract more (lower V/V0) and dent more (larger dent depth):")
    for t in times:
        check("V/V0 at %g h increases with fibroglandular %%" % t, fb, fbx, V(t), True)
    check("minimum V/V0 increases with fibroglandular %", fb, fbx, lambda r: r.vmin()[0], True)
    check("dent depth at 4 weeks decreases with fibroglandular %", fb, fbx, lambda r: r.surface("week4")[0], False)
    check("dent depth at the end (%s h) decreases with fibroglandular %%" % hstr(a.until), fb, fbx,
          lambda r: r.surface("last")[0], False)
    R.finish()


# ---------------------------------------------------------------- speed against error (issue 9)

def pareto(points):
    """Indices of the points (cost, error) not dominated by another (<= in both, < in one)."""
    out = []
    for i, (c, e) in enumerate(points):
        if c is None or e is None:
            continue
        dom = any(c2 is not None and e2 is not None and c2 <= c and e2 <= e and (c2 < c or e2 < e)
                  for j, (c2, e2) in enumerate(points) if j != i)
        if not dom:
            out.append(i)
    return out


def cmd_speed(argv):
    global PROG
    PROG = "bench/speed_error.sh"
    argv, extra = split_passthrough(argv)
    default_cases = "quick coarse standard standard-tol2 coarse-tol0.5"
    ap = argparse.ArgumentParser(prog=PROG, description=(
        "Speed against error for the reference patient (issue 9): one row per way of running it "
        "(FIDELITY[-bdf2][-tolS], S = BCS_TOL_SCALE, -bdf2 = BDF2 time stepping (BCS_TIME_ORDER=2); "
        "fidelity quick|coarse|standard|fine, -p2 = tet10, "
        "BCS_FBAR=0 for plain tet4 through the environment), with wall and CPU time, peak memory, "
        "V/V0 at 1 week, 16 days, 4 and 16 weeks, dent depth and nipple displacement, their errors "
        "against the reference, and the Pareto front over (wall time, largest V/V0 error). "
        "Options after -- go to every `bcsplan plan`."))
    ap.add_argument("--until", type=float, default=2688, help="end time, h (default 2688)")
    ap.add_argument("--out", default="/tmp/bcs_speed", help="work folder (default /tmp/bcs_speed)")
    ap.add_argument("--cases", default=default_cases, help='cases, default "%s"' % default_cases)
    ap.add_argument("--ref", default=None,
                    help="case giving the reference for every error (run if not in --cases); default: the "
                         "recorded converged V/V0 (bench/converged_reference.json) and, for the surface "
                         "metrics, the finest case run")
    ap.add_argument("--params", default="harbin2023", help="parameter set (default harbin2023)")
    ap.add_argument("--force", action="store_true", help="rerun cases even when --out holds them")
    ap.add_argument("--md", action="store_true", help="print Markdown tables (for the README)")
    a = ap.parse_args(argv)
    cases = a.cases.split()
    if not cases:
        die("--cases is empty")
    if a.ref and a.ref not in cases:
        cases.append(a.ref)
    R = Runner(a.out, a.force)
    runs = {}
    for c in cases:
        fid, tol = parse_case(c)
        args = ["--params", a.params, "--fidelity", fid, "--until", hstr(a.until)] + extra
        runs[c] = R.run("%s_%s_%sh%s" % (tag(a.params), tag(c), hstr(a.until), opts_tag(extra)), args,
                        case_env(c))
    times = [t for t in (168.0, 384.0, 672.0, 2688.0) if t <= a.until + 1e-9]
    # the reference
    rec = load_json(os.path.join(ROOT, "bench", "converged_reference.json"), {})
    refV, refname = {}, None
    if a.ref:
        rr = runs.get(a.ref)
        if rr is None:
            die("the reference case %s failed" % a.ref, 1)
        refname = "case " + a.ref
        refV = {t: rr.at("cavity_volume_fraction", t) for t in times}
        refS = rr
    else:
        if a.params != rec.get("params"):
            die("no recorded reference for --params %s: give --ref CASE" % a.params)
        refname = "recorded converged values (bench/converged_reference.json: %s)" % rec.get("short", "?")
        refV = {t: rec["volume_fraction"]["%g" % t]["value"] for t in times}
        order = lambda c: ({"quick": 0, "coarse": 1, "standard": 2, "fine": 3}.get(parse_case(c)[0].replace("-p2", ""), 0)
                           + (0.5 if c.split("-tol")[0].endswith("-p2") else 0), -parse_case(c)[1])
        done = [c for c in cases if runs[c] is not None]
        refS = runs[max(done, key=order)] if done else None
    srf = lambda r: r.surface("last") if r is not None else (None, None, None)
    sref = srf(refS)
    surf_ref_name = ("the case %s" % [c for c in cases if runs[c] is refS][0]) if refS is not None else "none"

    def err_pts(v, t):
        return None if (v is None or refV.get(t) is None) else 100.0 * (v - refV[t])

    rows, pts = [], []
    for c in cases:
        r = runs[c]
        if r is None:
            rows.append([c] + ["FAILED"] + [""] * (8 + 2 * len(times)))
            pts.append((None, None))
            continue
        s = r.solve
        vs = [r.at("cavity_volume_fraction", t) for t in times]
        es = [err_pts(v, t) for v, t in zip(vs, times)]
        emax = max((abs(e) for e in es if e is not None), default=None)
        dent, nip, _ = srf(r)
        pc = lambda v, ref: "n/a" if v is None or ref in (None, 0) else "%+.0f %%" % (100.0 * (v - ref) / ref)
        wall = r.meta.get("plan_wall_s")
        rows.append([c, "%s" % s.get("nnodes"), fmt(wall, "%.0f", "n/a"), fmt(r.meta.get("plan_cpu_s"), "%.0f", "n/a"),
                     fmt(r.meta.get("peak_rss_mb"), "%.0f", "n/a"),
                     "%s (%s)" % (s.get("steps"), s.get("rejected_steps"))] +
                    ["%s (%s)" % (fmt(v, "%.4f"), fmt(e, "%+.1f", "-")) for v, e in zip(vs, es)] +
                    [fmt(emax, "%.1f", "n/a"),
                     "%s (%s)" % (fmt(dent, "%.2f", "n/a"), pc(dent, sref[0]) if r is not refS else "ref"),
                     "%s (%s)" % (fmt(nip, "%.2f", "n/a"), pc(nip, sref[1]) if r is not refS else "ref")])
        pts.append((wall, emax))
    front = set(pareto(pts))
    tb = Table("Speed against error, reference patient, %s, %s h (errors: V/V0 in points against the %s; "
               "surface metrics at the end against %s)" % (a.params, hstr(a.until), refname, surf_ref_name),
               ["case", "nodes", "wall s", "CPU s", "peak MB", "steps (rej)"] +
               ["V/V0 %g h (err)" % t for t in times] + ["max err pts", "dent mm (err)", "nipple mm (err)", "Pareto"],
               a.md)
    for i, row in enumerate(rows):
        if row[1] != "FAILED":
            row.append("*" if i in front else "")
        tb.add(*row)
    loads = [runs[c].meta.get("load1_at_end") for c in cases if runs[c] is not None]
    tb.note("Pareto (*): no other row is both faster (wall) and closer (largest |V/V0 error|). Wall and CPU are "
            "the whole `bcsplan plan` (mesh from the cache when reused), peak MB its maximum resident set. "
            "1-min load average at the end of each run: %s on %s cores (a load above the core count "
            "inflates wall times, not CPU)." % (", ".join(fmt(x, "%.1f", "?") for x in loads), os.cpu_count()))
    if not a.ref and rec:
        te = rec.get("time_error_pts") or {}
        tb.note("reference V/V0 %s; its own time error (bench/converged_reference.json): %s points; "
                "its spatial error is not measured" % (
                    ", ".join("%g h %.4f" % (t, refV[t]) for t in times),
                    ", ".join("%g h %s" % (t, "%.1f" % te["%g" % t] if te.get("%g" % t) is not None else "n/m")
                              for t in times)))
    tb.show()
    R.finish()


def main():
    sys.stdout.reconfigure(line_buffering=True)
    cmds = {"calibration": cmd_calibration, "convergence": cmd_convergence, "trends": cmd_trends,
            "speed": cmd_speed}
    if len(sys.argv) < 2 or sys.argv[1] not in cmds:
        die("usage: healing_bench.py calibration|convergence|trends|speed [options] (see bench/*.sh)")
    try:
        cmds[sys.argv[1]](sys.argv[2:])
    except KeyboardInterrupt:
        die("interrupted", 130)


if __name__ == "__main__":
    main()
