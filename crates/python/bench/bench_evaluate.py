#!/usr/bin/env python3
"""Throughput of `wsmap.Mechanism.evaluate` beside the engine and a numpy + Pinocchio loop.

Measured side by side in one run, on one machine, for the UR5 (data/robots/ur5.toml):

1. `mech.evaluate(Q)` on --n configurations, uniform within the joint limits (seeded);
2. the engine's own rate: `wsmap bench --count N --threads T`, its map-only (raw = false) row,
   alternated with (1) (A B A B ...) so that each ratio evaluate/engine is measured pairwise;
3. a Python loop of `pinocchio.computeFrameJacobian` (tool0, LOCAL_WORLD_ALIGNED: the twist of
   the tool origin in world axes, rows [v; w], as wsmap's task Jacobian) and
   `np.linalg.svd(J, compute_uv=False)`, checked against `wsmap eval` on ur5_urdf.toml
   (wsmap's mechanism read from the same URDF).

    python bench_evaluate.py [--n 1000000] [--repeat 3] [--threads T] [--wsmap PATH]
                             [--pin-n 20000] [--svd NAME] [--skip-pinocchio] [--skip-evaluate]

The wsmap binary: --wsmap, else $WSMAP_BIN, else target/release/wsmap in the repository.
"""

import argparse
import csv
import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
ROBOTS = ROOT / "data" / "robots"
EPS = np.finfo(float).eps


def cpu_info():
    """(model name, whether the CPU has AVX-512F)."""
    model = None
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        model = next((l.split(":", 1)[1].strip() for l in out.splitlines()
                      if l.startswith("Model name")), None)
    except (OSError, subprocess.CalledProcessError):
        pass
    try:
        cpuinfo = Path("/proc/cpuinfo").read_text()
    except OSError:
        cpuinfo = ""
    if model is None:
        model = next((l.split(":", 1)[1].strip() for l in cpuinfo.splitlines()
                      if l.startswith("model name")), "unknown")
    avx512 = any(l.startswith("flags") and "avx512f" in l.split() for l in cpuinfo.splitlines())
    return model, avx512


def default_threads():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def uniform(lower, upper, n, seed):
    return np.random.default_rng(seed).uniform(lower, upper, size=(n, len(lower)))


def find_wsmap(arg):
    path = Path(arg or os.environ.get("WSMAP_BIN") or ROOT / "target" / "release" / "wsmap")
    if not path.is_file():
        sys.exit(f"bench_evaluate: no wsmap binary at {path} (use --wsmap or WSMAP_BIN)")
    return str(path)


def engine_rate(wsmap, n, threads, svd):
    """Configurations/s of `wsmap bench`'s map-only row at `threads` threads, and its backend."""
    cmd = [wsmap, "bench", "--count", str(n), "--threads", str(threads)]
    if svd:
        cmd += ["--svd", svd]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    backend = lines[0].split("SVD backend", 1)[1].split(";")[0].strip() if "SVD backend" in lines[0] else "?"
    for line in lines:
        cells = line.split()  # isa threads raw configs/s seconds
        if len(cells) == 5 and cells[1] == str(threads) and cells[2] == "false":
            return float(cells[3]), backend
    sys.exit(f"bench_evaluate: no map-only row for {threads} threads in `wsmap bench` output:\n{out}")


def evaluate_rate(mech, Q, threads, svd):
    t0 = time.perf_counter()
    mech.evaluate(Q, svd=svd, threads=threads)
    return len(Q) / (time.perf_counter() - t0)


def cli_eval(wsmap, mechanism, Q, names, task):
    """`wsmap eval` on Q (columns checked by the header `names`): {column: float array}."""
    with tempfile.TemporaryDirectory() as tmp:
        configs = Path(tmp) / "q.csv"
        np.savetxt(configs, Q, delimiter=",", fmt="%.17g", header=",".join(names), comments="")
        out = subprocess.run([wsmap, "eval", "--mechanism", str(mechanism), "--configs", str(configs),
                              "--task", task], capture_output=True, text=True, check=True).stdout
    rows = list(csv.DictReader(io.StringIO(out)))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("yoshikawa", "inv_condition", "condition")}


def pinocchio_loop(n, seed):
    """Time the per-configuration Pinocchio + numpy loop; return (rate, Q, joint names, Jacobians, measures)."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(ROBOTS / "ur5.urdf"))
    data = model.createData()
    tool = model.getFrameId("tool0")
    names = list(model.names)[1:]
    assert model.nq == model.nv == len(names) == 6, "ur5.urdf: expected 6 one-DOF joints"
    Q = uniform(model.lowerPositionLimit, model.upperPositionLimit, n, seed)
    yoshikawa, inv_condition = np.empty(n), np.empty(n)
    jacobians = np.empty((n, 6, 6))
    t0 = time.perf_counter()
    for i, q in enumerate(Q):
        J = pin.computeFrameJacobian(model, data, q, tool, pin.LOCAL_WORLD_ALIGNED)
        s = np.linalg.svd(J, compute_uv=False)
        yoshikawa[i], inv_condition[i] = s.prod(), s[-1] / s[0]
        jacobians[i] = J
    rate = n / (time.perf_counter() - t0)
    return rate, Q, names, jacobians, {"yoshikawa": yoshikawa, "inv_condition": inv_condition}


def rel_check(label, ours, ref, condition, power=1):
    """Max relative difference, and whether each is within 1e-9 + 100 eps kappa^power."""
    rel = np.abs(ours - ref) / np.abs(ref)
    ok = bool(np.all(rel <= 1e-9 + 100 * EPS * condition**power))
    print(f"  {label}: max relative difference {rel.max():.2e} (median {np.median(rel):.1e})"
          f"{'' if ok else '  <-- FAILS 1e-9 + 100 eps kappa'}")
    return ok


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="configurations for evaluate and the engine")
    ap.add_argument("--repeat", type=int, default=3, help="A B pairs (evaluate, engine)")
    ap.add_argument("--threads", type=int, default=0, help="threads (default: all this process may use)")
    ap.add_argument("--wsmap", help="wsmap binary (default $WSMAP_BIN, else target/release/wsmap)")
    ap.add_argument("--svd", help="SVD backend for both evaluate and the engine (default: each one's own)")
    ap.add_argument("--pin-n", type=int, default=20_000, help="configurations for the Pinocchio loop")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-pinocchio", action="store_true")
    ap.add_argument("--skip-evaluate", action="store_true", help="measure only the engine (and Pinocchio)")
    args = ap.parse_args()
    threads = args.threads or default_threads()
    wsmap_bin = find_wsmap(args.wsmap)
    model, avx512 = cpu_info()
    ok = True

    mech, ev_backend = None, None
    if not args.skip_evaluate:
        import wsmap

        ev_backend = args.svd or wsmap.DEFAULT_SVD

        mech = wsmap.Mechanism.load(str(ROBOTS / "ur5.toml"))
        Q = uniform(mech.limits[:, 0], mech.limits[:, 1], args.n, args.seed)
        mech.evaluate(Q, svd=args.svd, threads=threads)  # warm up: pages, thread pool, huge pages

    # (1) and (2), alternated.
    ev, en, backend = [], [], "?"
    for k in range(args.repeat):
        if mech is not None:
            ev.append(evaluate_rate(mech, Q, threads, args.svd))
        rate, backend = engine_rate(wsmap_bin, args.n, threads, args.svd)
        en.append(rate)
        pair = f"evaluate {ev[-1]:12,.0f}/s  engine {rate:12,.0f}/s  ratio {ev[-1] / rate:.3f}" if ev else \
            f"engine {rate:12,.0f}/s"
        print(f"pair {k + 1}: {pair}")

    # (3)
    pin_rate = None
    if not args.skip_pinocchio:
        import pinocchio

        pin_rate, Qp, names, jac, ref = pinocchio_loop(args.pin_n, args.seed)
        print(f"Pinocchio {pinocchio.__version__} loop: {pin_rate:,.0f}/s on {args.pin_n} configurations; "
              f"checks against wsmap eval --mechanism ur5_urdf.toml:")
        cli = cli_eval(wsmap_bin, ROBOTS / "ur5_urdf.toml", Qp, names, "all")
        ok &= rel_check("yoshikawa (all)", ref["yoshikawa"], cli["yoshikawa"], cli["condition"])
        ok &= rel_check("inv_condition (all)", ref["inv_condition"], cli["inv_condition"], cli["condition"])
        trans = np.linalg.svd(jac[:, :3], compute_uv=False).prod(axis=1)
        cli_t = cli_eval(wsmap_bin, ROBOTS / "ur5_urdf.toml", Qp, names, "trans")
        ok &= rel_check("yoshikawa (trans)", trans, cli_t["yoshikawa"], cli_t["condition"])
        if mech is not None:
            ours = mech.evaluate(Qp, svd=args.svd, threads=threads)
            ok &= rel_check("binding on ur5.toml, yoshikawa (all)", ours["yoshikawa"], ref["yoshikawa"],
                            ours["condition"])

    def stat(rates):
        return f"{max(rates):14,.0f} {statistics.median(rates):14,.0f}" if rates else f"{'-':>14} {'-':>14}"

    print()
    print(f"CPU: {model} (avx512f: {'yes' if avx512 else 'no'}); {threads} threads; "
          f"{args.n:,} UR5 configurations, {args.repeat} repetitions; SVD backend: "
          f"{'evaluate ' + ev_backend + ', ' if ev_backend else ''}engine {backend}")
    print(f"{'':28} {'best /s':>14} {'median /s':>14}")
    if ev:
        print(f"{'evaluate (binding)':28} {stat(ev)}")
    print(f"{'wsmap bench (map only)':28} {stat(en)}")
    if pin_rate is not None:
        print(f"{'Pinocchio + numpy loop':28} {pin_rate:14,.0f} {'(1 thread)':>14}")
    if ev:
        ratios = [a / b for a, b in zip(ev, en)]
        print(f"evaluate / engine: {statistics.median(ratios):.3f} (median of pairs; "
              f"{min(ratios):.3f}-{max(ratios):.3f})")
        if pin_rate is not None:
            print(f"evaluate / Pinocchio loop: {statistics.median(ev) / pin_rate:,.0f}x")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
