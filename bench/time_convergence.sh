#!/usr/bin/env bash
# bench/time_convergence.sh - the time-discretisation error of V/V0 on one mesh (issue 9).
#
# The reference patient on one fidelity's mesh (default quick-p2), run
#   - with FIXED steps (error control and change bounds off: BCS_TOL_SCALE=1000, --max-dt H)
#     for H in --dts (default "8 4 2 1"): the observed order of backward Euler and the
#     dt -> 0 limit by Richardson extrapolation of the two smallest steps (order 1);
#   - with the step-size controller at the time tolerances of each level (--levels: quick,
#     coarse, standard, fine; BCS_TOL_SCALE = that level's err_tol / the mesh level's), so
#     that each level's TIME error is read against the same mesh's dt -> 0 limit.
# Prints V/V0 at 168 / 384 / 672 h (or --times) and the errors in points.
#
#   bench/time_convergence.sh [--fidelity L] [--params SET] [--until H] [--dts "8 4 2 1"]
#                             [--levels "quick coarse standard fine"] [--out DIR] [--jobs J]
# Runs are reused from --out (default /tmp/bcs_timeconv) when complete; BCSPLAN selects the
# executable (default build/pipeline/bcsplan).
set -euo pipefail
command -v python3 >/dev/null || { echo "bench/time_convergence.sh: error: python3 not found" >&2; exit 2; }
exec python3 - "$@" <<'PYEOF'
import argparse, json, math, os, shutil, subprocess, sys, time
from concurrent.futures import ThreadPoolExecutor

ERR_TOL = {"quick": 3e-2, "coarse": 1e-2, "standard": 5e-3, "fine": 2e-3}  # solver/healing.c

ap = argparse.ArgumentParser(prog="bench/time_convergence.sh")
ap.add_argument("--fidelity", default="quick-p2")
ap.add_argument("--params", default="harbin2023")
ap.add_argument("--until", type=float, default=672.0)
ap.add_argument("--dts", default="8 4 2 1")
ap.add_argument("--levels", default="quick coarse standard fine")
ap.add_argument("--times", default="168 384 672")
ap.add_argument("--out", default="/tmp/bcs_timeconv")
ap.add_argument("--jobs", type=int, default=2)
ap.add_argument("--limit", default=None,
                help="the dt -> 0 values at --times to measure against (e.g. from a backward-"
                     "Euler run of this script), instead of this run's own extrapolation")
a = ap.parse_args()
exe = os.environ.get("BCSPLAN") or os.path.join(os.getcwd(), "build/pipeline/bcsplan")
if not os.access(exe, os.X_OK):
    sys.exit("bench/time_convergence.sh: error: %s is not an executable: build first "
             "(cmake --build build) or set BCSPLAN" % exe)
times = [float(t) for t in a.times.split()]
if any(t > a.until for t in times):
    sys.exit("bench/time_convergence.sh: error: --times must not exceed --until")
mesh_level = a.fidelity.split("-")[0]
if mesh_level not in ERR_TOL:
    sys.exit("bench/time_convergence.sh: error: --fidelity %s: not one of quick, coarse, "
             "standard, fine (optionally -p2)" % a.fidelity)
os.makedirs(a.out, exist_ok=True)
base = os.path.join(a.out, "mesh")
env0 = dict(os.environ)
env0["BCS_CACHE_DIR"] = os.path.join(a.out, "mesh_cache")
env0.pop("BCS_TOL_SCALE", None)
if not os.path.exists(os.path.join(base, "stiffness.json")):
    cmd = [exe, "mesh", "--fidelity", a.fidelity, "--params", a.params, "--out", base]
    print("mesh  ", " ".join(cmd), flush=True)
    subprocess.run(cmd, env=env0, check=True, stdout=subprocess.DEVNULL)

cases = []  # (name, tol_scale, max_dt or None)
for h in a.dts.split():
    cases.append(("dt%s" % h, 1000.0, float(h)))
for lv in a.levels.split():
    if lv not in ERR_TOL:
        sys.exit("bench/time_convergence.sh: error: --levels: unknown level %s" % lv)
    cases.append((lv, ERR_TOL[lv] / ERR_TOL[mesh_level], None))


def run(case):
    name, ts, mdt = case
    d = os.path.join(a.out, name)
    sj = os.path.join(d, "solve.json")
    if os.path.exists(sj):
        try:
            j = json.load(open(sj))
            if j.get("status") == "complete" and abs(j.get("t_reached_h", 0) - a.until) < 1e-9:
                return name, j, 0.0, "reused"
        except (OSError, ValueError):
            pass
    shutil.rmtree(d, ignore_errors=True)
    shutil.copytree(base, d)
    env = dict(env0)
    env["BCS_TOL_SCALE"] = repr(ts)
    cmd = [exe, "solve", d, "--until", "%g" % a.until]
    if mdt:
        cmd += ["--max-dt", "%g" % mdt]
    t0 = time.time()
    with open(d + ".log", "w") as log:
        r = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
    if r.returncode:
        return name, None, time.time() - t0, "failed (see %s.log)" % d
    return name, json.load(open(sj)), time.time() - t0, "BCS_TOL_SCALE=%g %s" % (ts, " ".join(cmd))


with ThreadPoolExecutor(max_workers=max(1, a.jobs)) as ex:
    results = list(ex.map(run, cases))
for name, j, w, how in results:
    print("run   %-9s %s%s" % (name, how, "" if how == "reused" else " (%.0f s)" % w))


def curve(name):
    """V/V0 at the requested times from the run's curves.csv (exact save times)."""
    out = {}
    with open(os.path.join(a.out, name, "curves.csv")) as f:
        hdr = f.readline().strip().split(",")
        it, iv = hdr.index("time_h"), hdr.index("cavity_volume_fraction")
        for line in f:
            v = line.strip().split(",")
            t = float(v[it])
            for tt in times:
                if abs(t - tt) < 1e-6:
                    out[tt] = float(v[iv])
    return out


ok = {n: j for n, j, _, _ in results if j}
V = {n: curve(n) for n in ok}
dts = sorted((float(n[2:]), n) for n in ok if n.startswith("dt"))
limit, order = {}, {}
if len(dts) >= 2:
    (h1, n1), (h2, n2) = dts[0], dts[1]
    for t in times:
        if t in V[n1] and t in V[n2]:
            # first order: x(h) = x0 + C h  ->  x0 = (h2 x(h1) - h1 x(h2)) / (h2 - h1)
            limit[t] = (h2 * V[n1][t] - h1 * V[n2][t]) / (h2 - h1)
limit_src = "Richardson, order 1, from %g and %g h" % (dts[0][0], dts[1][0]) if len(dts) >= 2 else None
if a.limit:
    lv = [float(v) for v in a.limit.split()]
    if len(lv) != len(times):
        sys.exit("bench/time_convergence.sh: error: --limit needs one value per --times entry")
    limit = dict(zip(times, lv))
    limit_src = "given by --limit"
if len(dts) >= 3:
    (h1, n1), (h2, n2), (h3, n3) = dts[0], dts[1], dts[2]
    for t in times:
        try:
            d21, d32 = V[n2][t] - V[n1][t], V[n3][t] - V[n2][t]
            order[t] = math.log(abs(d32 / d21)) / math.log(h3 / h2) if d21 and d32 else None
        except KeyError:
            order[t] = None

print()
print("**Time-discretisation error of V/V0, reference patient, %s, mesh %s, to %g h**"
      % (a.params, a.fidelity, a.until))
print()
hdr = ["case", "steps (rej)", "wall s"] + ["V/V0 %g h (err)" % t for t in times]
print("| " + " | ".join(hdr) + " |")
print("|" + "---|" * len(hdr))
for n, j, w, _ in results:
    if not j:
        print("| %s | failed |" % n)
        continue
    cells = [n if not n.startswith("dt") else "fixed dt %s h" % n[2:],
             "%d (%d)" % (j["steps"], j["rejected_steps"]), "%.0f" % j["wall_s"]]
    for t in times:
        v = V[n].get(t)
        if v is None:
            cells.append("n/r")
        elif t in limit:
            cells.append("%.4f (%+.1f)" % (v, 100 * (v - limit[t])))
        else:
            cells.append("%.4f" % v)
    print("| " + " | ".join(cells) + " |")
if limit:
    print("| dt -> 0 (%s) | | | " % limit_src
          + " | ".join("%.4f" % limit[t] if t in limit else "n/r" for t in times) + " |")
print()
if order:
    print("observed order of the fixed-step runs (from %g, %g, %g h): " % (dts[0][0], dts[1][0], dts[2][0])
          + ", ".join("%g h %s" % (t, "%.2f" % order[t] if order.get(t) is not None else "n/r")
                      for t in times))
print("errors in points of V/V0 against the dt -> 0 limit on the same mesh: the time "
      "discretisation alone (the levels' rows use their own time tolerances on this mesh); "
      "time order %s (env BCS_TIME_ORDER)" % (os.environ.get("BCS_TIME_ORDER") or "1"))
PYEOF
