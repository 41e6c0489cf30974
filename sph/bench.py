"""SPH speed benchmark (`make bench`): the classic 2D collapse, a 1 m x 2 m column in a 4 m x 3 m tank.

Each case runs in its own process (so that its thread count and peak memory are its own), first a few steps
to compile, then 0.1 s of flow. Recorded per case and thread count: particles, steps, wall seconds,
particle-steps per second, interactions per second (pairs within 2h, counted once per particle and force
evaluation) and peak resident memory per particle. A second table times each switchable term on and off at
the middle resolution, to show that a term that is off costs nothing.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

CASES = {"dr0.03": 0.03, "dr0.015": 0.015, "dr0.0075": 0.0075}
TERMS = {"all terms": {}, "tensile off": {"tensile": False}, "xsph off": {"xsph_eps": 0.0},
         "shepard off": {"shepard_every": 0}, "viscosity off": {"alpha": 0.0}}


def one_case(dr: float, flow_time: float, overrides: dict) -> dict:
    """Run in this process and return the measurements (called in a child process)."""
    import resource
    import time

    import numpy as np

    from sph.config import SPHSettings
    from sph.geometry import Geometry
    from sph.simulate import Problem, Solver

    geo = Geometry(length=4.0, height=3.0, gate_x=1.0, h0=2.0, h1=0.0)
    settings = SPHSettings(dr=dr, vtk=False, **overrides)
    warm = Solver(Problem(geo, SPHSettings(dr=0.1, vtk=False, **overrides), 1.0, (1.0,)))
    warm.set_gate("none")
    for _ in range(3):
        warm.advance(1.0)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    solver = Solver(Problem(geo, settings, flow_time, (flow_time,)))
    solver.set_gate("none")
    t0 = time.perf_counter()
    while solver.t < flow_time:
        solver.advance(flow_time)
    wall = time.perf_counter() - t0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    n = solver.x.size
    return {"particles": n, "steps": solver.step, "wall_s": wall,
            "particle_steps_per_s": n * solver.step / wall, "interactions_per_s": solver.interactions / wall,
            "peak_bytes_per_particle": max(rss1 - rss0, 0) / n, "max_speed": float(np.hypot(solver.u, solver.v).max())}


def _child(dr, flow_time, threads, overrides) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    code = (f"import json, sph.bench as b; print(json.dumps(b.one_case({dr!r}, {flow_time!r}, {overrides!r})))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="reports/bench/sph.json")
    parser.add_argument("--flow-time", type=float, default=0.1)
    parser.add_argument("--cases", nargs="*", default=list(CASES))
    parser.add_argument("--threads", nargs="*", type=int, default=[1, 2])
    parser.add_argument("--repeat", type=int, default=3, help="runs of the term table (median kept)")
    args = parser.parse_args(argv)
    records = []
    for case in args.cases:
        for threads in args.threads:
            r = _child(CASES[case], args.flow_time, threads, {})
            records.append({"case": case, "threads": threads, **r})
            print(f"{case:9s} threads={threads} particles={r['particles']:6d} steps={r['steps']:5d} "
                  f"wall={r['wall_s']:7.2f} s  {r['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s  "
                  f"{r['interactions_per_s'] / 1e9:6.3f} G interactions/s  "
                  f"{r['peak_bytes_per_particle']:6.0f} B/particle", flush=True)
    terms = []
    threads = max(args.threads)
    for name, overrides in TERMS.items():
        walls = sorted(_child(CASES["dr0.015"], args.flow_time, threads, overrides)["wall_s"]
                       for _ in range(args.repeat))
        terms.append({"terms": name, "threads": threads, "median_wall_s": walls[len(walls) // 2]})
    base = terms[0]["median_wall_s"]
    for t in terms:
        t["ratio_to_all_terms"] = t["median_wall_s"] / base
        print(f"{t['terms']:14s} median {t['median_wall_s']:7.3f} s  ratio {t['ratio_to_all_terms']:.3f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(records, indent=2) + "\n")
    terms_out = out.with_name(out.stem + "_terms.json")
    terms_out.write_text(json.dumps(terms, indent=2) + "\n")
    print(f"wrote {out} and {terms_out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
