"""SPH speed benchmark (`make bench`), four tables in reports/bench/.

- sph.json: the classic 2D collapse, a 1 m x 2 m column in a 4 m x 3 m tank, at three spacings and 1 and 2
  threads, 0.1 s of flow after a few steps to compile: particles, steps, wall seconds, particle-steps per second,
  interactions per second (pairs within 2h, counted once per particle and force evaluation) and peak resident
  memory per particle; plus a memory case of about a million particles for a few steps (target: < 0.5 kB each).
- sph_terms.json: each switchable term off at the middle spacing on one thread, the kernels timed on one state,
  all variants interleaved in one process, per particle-step (a whole run would mix in the term's effect on the
  flow and the step count): a term that is off costs nothing, and the ratio shows its share.
- sph_activity.json: the section-5 coarse tier and a section-3 wet bed with and without activity tracking
  (`sph.activity`), in one run of the bench, as ratios.
- sph_profile.json: the wall time of a collapse run and of a tracked section-5 channel split over the kernels of a
  step, with how often each runs (where the time goes).
The float32 measurement (reports/bench/sph_precision.json: float32 pair terms no faster than float64, so the
solver has no float32 switch) is kept as a record; its hand-written copy of the pair loop is no longer benched.
Each case runs in its own process, so that its thread count and peak memory are its own.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

CASES = {"dr0.03": 0.03, "dr0.015": 0.015, "dr0.0075": 0.0075}
MEMORY_CASE = ("dr0.0014 (memory)", 0.0014, 5)  # name, dr, steps: 1.02 million fluid particles
COLLAPSE = (4.0, 3.0, 1.0, 2.0, 0.0)  # Geometry(length, height, gate_x, h0, h1) of the classic collapse
# name: (geometry, dr, flow time): the section-5 coarse tier (h1 = 3 m) and a section-3 wet bed at 0.25 m
ACTIVITY_CASES = {"sec5 h1=3 dr=1 50s": ((2000.0, 14.0, 1000.0, 10.0, 3.0), 1.0, 50.0),
                  "sec3 h1=4.5 dr=0.25 7.6s": ((200.0, 14.0, 100.0, 10.0, 4.5), 0.25, 7.6)}
# name: (geometry, dr, flow time (0: --flow-time), settings) of the step profiles, one thread: the collapse, and the
# section-5 channel shortened to 600 m (nothing reaches its ends in 6 s) at 0.3 m with the study's c0 dt / h = 0.3
PROFILE_CASES = {"collapse dr=0.015": (COLLAPSE, 0.015, 0.0, {}),
                 "sec5 h1=3 600 m dr=0.3 6s": ((600.0, 14.0, 300.0, 10.0, 3.0), 0.3, 6.0,
                                               {"dt": 0.0006, "activity": True})}
TERMS = {"all terms": {}, "tensile off": {"tensile": False}, "xsph off": {"xsph_eps": 0.0},
         "shepard off": {"shepard_every": 0}, "viscosity off": {"alpha": 0.0}}


def one_case(dr: float, flow_time: float, overrides: dict, max_steps: int = 0, geometry=COLLAPSE) -> dict:
    """Run in this process and return the measurements (called in a child process); `max_steps` > 0 stops
    after that many steps."""
    import resource
    import time

    import numpy as np

    from sph.config import SPHSettings
    from sph.geometry import Geometry
    from sph.simulate import Problem, Solver

    geo = Geometry(*geometry)
    settings = SPHSettings(dr=dr, vtk=False, **overrides)
    warm = Solver(Problem(geo, SPHSettings(dr=0.1, vtk=False, **overrides), 1.0, (1.0,)))
    warm.set_gate("none")
    for _ in range(max(3, settings.shepard_every + 1)):  # every kernel of a step, the Shepard filter too
        warm.advance(1.0)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    solver = Solver(Problem(geo, settings, flow_time, (flow_time,)))
    solver.set_gate("none")
    solver.start_activity()
    t0 = time.perf_counter()
    while solver.time.t < flow_time and not (max_steps and solver.time.step >= max_steps):
        solver.advance(flow_time)
    wall = time.perf_counter() - t0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    n, steps, st = solver.state.size, solver.time.step, solver.state
    return {"particles": n, "steps": steps, "wall_s": wall,
            "particle_steps_per_s": n * steps / wall, "interactions_per_s": solver.interactions / wall,
            "peak_bytes_per_particle": max(rss1 - rss0, 0) / n, "max_speed": float(np.hypot(st.u, st.v).max()),
            "active_share_of_steps": solver.activity.active_steps / (n * steps)}


def term_costs(dr: float, rounds: int) -> list[dict]:
    """Cost of the switchable kernels with each term of TERMS off, on one state (called in a child process).

    After 50 steps of the collapse with all terms, each variant's pair loop (compiled from its settings, as a scene
    would get it; variants with the same switches share one loop and its timing) and the Shepard filter are timed
    on that state: `rounds` rounds, each timing every loop in turn over 10 calls, and the median round is kept.
    Timing all variants in one process, interleaved, makes the ratios robust to the load of a shared machine;
    timing kernels on one state keeps a term's flow effect (steps, list rebuilds) out of its cost. A step is two
    pair-loop evaluations plus 1/shepard_every of a filter."""
    import time

    import numpy as np

    from sph.config import SPHSettings
    from sph.geometry import Geometry
    from sph.scheme import shepard_filter
    from sph.simulate import Problem, Solver

    def solver(overrides):
        return Solver(Problem(Geometry(*COLLAPSE), SPHSettings(dr=dr, vtk=False, **overrides), 1.0, (1.0,)))

    ref = solver({})
    ref.set_gate("none")
    for _ in range(50):
        ref.advance(1.0)
    st, lists, b = ref.state, ref.lists, ref._buf
    walls, out = ref.boundary(ref.time.t), np.empty_like(st.rho)
    state = (st.x, st.y, st.u, st.v, st.rho, st.n_active, lists.nbr, lists.count, walls, ref.wall)
    buffers = (b["ax"], b["ay"], b["drho"], b["xu"], b["xv"], b["mu"], st.nnb)

    def shepard():
        shepard_filter(st.x, st.y, st.rho, st.active, lists.nbr, lists.count, ref.wall, ref.h, ref.consts.mass, out)

    # name -> (its pair loop's switches, shepard_every); switches -> timed call
    variants: dict[str, tuple] = {}
    loops: dict = {}
    for name, overrides in TERMS.items():
        v = solver(overrides)
        loops.setdefault(v.switches, lambda fn=v.rates_fn, c=v.consts: fn(*state, c, *buffers))
        variants[name] = (v.switches, v.problem.settings.shepard_every)
    rates_s: dict = {k: [] for k in loops}
    shepard_s: list[float] = []

    def timed(fn):
        t0 = time.perf_counter()
        for _ in range(10):
            fn()
        return (time.perf_counter() - t0) / 10

    for rates in loops.values():
        rates()  # compile
    shepard()
    for _ in range(rounds):
        for switches, rates in loops.items():
            rates_s[switches].append(timed(rates))
        shepard_s.append(timed(shepard))
    n = st.size
    shepard_t = float(np.median(shepard_s))
    rows = []
    for name, (switches, every) in variants.items():
        rates_t = float(np.median(rates_s[switches]))
        step = 2 * rates_t + (shepard_t / every if every else 0.0)
        rows.append({"terms": name, "particles": n, "rates_ns_per_particle": 1e9 * rates_t / n,
                     "ns_per_particle_step": 1e9 * step / n})
    return rows


def profile_step(dr: float, flow_time: float, geometry=COLLAPSE, overrides=None) -> list[dict]:
    """Wall seconds of each kernel of the step over one run (called in a child process): every kernel that the
    solver's parts call is wrapped in a timer, and so is the reordering of the particles
    (`NeighbourLists.reorder`, less the binning and list build inside it); the rest is the Python of the step
    loop."""
    import importlib
    import time

    from sph.config import SPHSettings
    from sph.geometry import Geometry
    from sph.problem import Problem
    from sph.solver import Solver

    spent: dict[str, float] = {}
    calls: dict[str, int] = {}

    def timed(name, fn):
        def wrapper(*a):
            t0 = time.perf_counter()
            out = fn(*a)
            spent[name] = spent.get(name, 0.0) + time.perf_counter() - t0
            calls[name] = calls.get(name, 0) + 1
            return out
        return wrapper

    parts = {("sph.lists", "bin_particles"): "cell binning", ("sph.lists", "build_neighbour_list"): "neighbour list",
             ("sph.solver", "_predict"): "predictor", ("sph.solver", "_correct"): "corrector",
             ("sph.integrate", "_largest_rates"): "time step", ("sph.solver", "shepard_filter"): "Shepard filter",
             ("sph.guards", "_first_bad"): "guards after a Shepard filter (else in the corrector)",
             ("sph.activity", "spread_activity"): "activity update",
             ("sph.lists", "relative_reach"): "list check (relative displacements)"}
    geo = Geometry(*geometry)
    overrides = overrides or {}
    for warm in (True, False):
        spent.clear()
        calls.clear()
        saved = {(m, k): getattr(importlib.import_module(m), k) for m, k in parts}
        for (m, k), name in parts.items():
            setattr(importlib.import_module(m), k, timed(name, saved[m, k]))
        try:
            settings = SPHSettings(dr=0.0 if warm else dr, vtk=False, **overrides)  # warm: the default spacing
            solver = Solver(Problem(geo, settings, flow_time, (flow_time,)))
            solver.rates_fn = timed("pair loop (rates)", solver.rates_fn)
            sort = solver.lists.reorder

            def reorder():
                t0, listed = time.perf_counter(), spent.get("neighbour list", 0.0) + spent.get("cell binning", 0.0)
                sort()
                inner = spent.get("neighbour list", 0.0) + spent.get("cell binning", 0.0) - listed
                spent["reordering"] = spent.get("reordering", 0.0) + time.perf_counter() - t0 - inner
                calls["reordering"] = calls.get("reordering", 0) + 1
            solver.lists.reorder = reorder  # type: ignore[method-assign]
            solver.set_gate("none")
            solver.start_activity()
            t0 = time.perf_counter()
            while solver.time.t < flow_time and not (warm and solver.time.step > 41):
                solver.advance(flow_time)
            wall = time.perf_counter() - t0
        finally:
            for (m, k), fn in saved.items():
                setattr(importlib.import_module(m), k, fn)
    rows = [{"part": k, "wall_s": v, "share": v / wall, "calls_per_step": calls[k] / solver.time.step}
            for k, v in sorted(spent.items(), key=lambda kv: -kv[1])]
    rest = wall - sum(spent.values())
    return rows + [{"part": "the rest (Python step loop, small arrays)", "wall_s": rest, "share": rest / wall,
                    "calls_per_step": 1.0}]


def _child(threads: int, call: str, *args):
    """`sph.bench.<call>(*args)` in a process of its own with `threads` Numba threads; its JSON result."""
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    code = f"import json, sph.bench as b; print(json.dumps(b.{call}(*{args!r})))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="reports/bench/sph.json")
    parser.add_argument("--flow-time", type=float, default=0.1)
    parser.add_argument("--cases", nargs="*", default=list(CASES))
    parser.add_argument("--threads", nargs="*", type=int, default=[1, 2])
    parser.add_argument("--repeat", type=int, default=5,
                        help="term table: 8 x this many timed rounds (the median is kept)")
    parser.add_argument("--tables", nargs="*", default=["speed", "terms", "activity", "profile"])
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if "speed" in args.tables:
        _speed(args, out)
    if "terms" in args.tables:
        _terms(args, out.with_name(out.stem + "_terms.json"))
    if "activity" in args.tables:
        _activity(max(args.threads), out.with_name(out.stem + "_activity.json"))
    if "profile" in args.tables:
        _profile(args, out.with_name(out.stem + "_profile.json"))
    return 0


def _write(path: Path, rows: list):
    path.write_text(json.dumps(rows, indent=2) + "\n")
    print(f"wrote {path}", flush=True)


def _speed(args, out: Path):
    records = []
    runs = [(case, CASES[case], 0) for case in args.cases] + [MEMORY_CASE]
    for case, dr, max_steps in runs:
        for threads in args.threads if not max_steps else [max(args.threads)]:
            r = _child(threads, "one_case", dr, args.flow_time, {}, max_steps)
            records.append({"case": case, "threads": threads, **r})
            print(f"{case:17s} threads={threads} particles={r['particles']:6d} steps={r['steps']:5d} "
                  f"wall={r['wall_s']:7.2f} s  {r['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s  "
                  f"{r['interactions_per_s'] / 1e9:6.3f} G interactions/s  "
                  f"{r['peak_bytes_per_particle']:6.0f} B/particle", flush=True)
    _write(out, records)


def _terms(args, out: Path):
    terms = [{"threads": 1, **r} for r in _child(1, "term_costs", CASES["dr0.015"], max(8 * args.repeat, 40))]
    base = terms[0]["ns_per_particle_step"]
    for t in terms:
        t["ratio_to_all_terms"] = t["ns_per_particle_step"] / base
        print(f"{t['terms']:14s} {t['ns_per_particle_step']:6.1f} ns per particle-step (pair loop "
              f"{t['rates_ns_per_particle']:6.1f} ns per particle and evaluation), ratio {t['ratio_to_all_terms']:.3f}")
    _write(out, terms)


def _activity(threads: int, out: Path):
    """Each case with and without activity tracking, in one run of the bench: wall and particle-step ratios."""
    rows = []
    for case, (geometry, dr, flow_time) in ACTIVITY_CASES.items():
        pair = [_child(threads, "one_case", dr, flow_time, {"activity": on}, 0, geometry) for on in (False, True)]
        for on, r in zip((False, True), pair):
            rows.append({"case": case, "activity": on, "threads": threads, **{k: r[k] for k in (
                "particles", "steps", "wall_s", "particle_steps_per_s", "active_share_of_steps")}})
        off, on = pair
        rows[-1]["wall_ratio_to_untracked"] = on["wall_s"] / off["wall_s"]
        print(f"{case:26s} particles={off['particles']:6d} untracked {off['wall_s']:7.1f} s, tracked "
              f"{on['wall_s']:7.1f} s (ratio {on['wall_s'] / off['wall_s']:.3f}), active share of particle-steps "
              f"{on['active_share_of_steps']:.3f}", flush=True)
    _write(out, rows)


def _profile(args, out: Path):
    rows = []
    for case, (geometry, dr, flow_time, overrides) in PROFILE_CASES.items():
        flow_time = flow_time or args.flow_time
        for r in _child(1, "profile_step", dr, flow_time, geometry, overrides):
            rows.append({"case": case, **r})
            print(f"{case:28s} {r['part']:42s} {r['wall_s']:7.3f} s  {100 * r['share']:5.1f} %  "
                  f"{r['calls_per_step']:.3f} calls per step", flush=True)
    _write(out, rows)


if __name__ == "__main__":
    sys.exit(main())
