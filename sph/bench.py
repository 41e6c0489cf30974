"""SPH speed benchmark (`make bench`), five tables in reports/bench/.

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
- sph_precision.json: the pair terms in float32 against float64, one loop body compiled for each, timed
  interleaved on one collapse state, with the forces' difference (why the solver has no float32 switch).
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
    while solver.t < flow_time and not (max_steps and solver.step >= max_steps):
        solver.advance(flow_time)
    wall = time.perf_counter() - t0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    n = solver.x.size
    return {"particles": n, "steps": solver.step, "wall_s": wall,
            "particle_steps_per_s": n * solver.step / wall, "interactions_per_s": solver.interactions / wall,
            "peak_bytes_per_particle": max(rss1 - rss0, 0) / n, "max_speed": float(np.hypot(solver.u, solver.v).max()),
            "active_share_of_steps": solver.active_steps / (n * solver.step)}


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
    walls, b, out = ref._boundary(ref.t), ref._buf, np.empty_like(ref.rho)
    state = (ref.x, ref.y, ref.u, ref.v, ref.rho, ref.n_active, ref._nbr, ref._count, walls)
    buffers = (b["ax"], b["ay"], b["drho"], b["xu"], b["xv"], b["mu"], ref._nnb)

    def shepard():
        shepard_filter(ref.x, ref.y, ref.rho, ref.active, ref._nbr, ref._count, ref.h, ref.consts.mass, out)

    variants, loops = {}, {}  # name -> (its pair loop's switches, shepard_every); switches -> timed call
    for name, overrides in TERMS.items():
        v = solver(overrides)
        consts = v.consts.as_tuple()
        loops.setdefault(v.switches, lambda fn=v.rates_fn, c=consts: fn(*state, c, *buffers))
        variants[name] = (v.switches, v.p.settings.shepard_every)
    rates_s, shepard_s = {k: [] for k in loops}, []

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
    n = ref.x.size
    shepard_t = float(np.median(shepard_s))
    rows = []
    for name, (switches, every) in variants.items():
        rates_t = float(np.median(rates_s[switches]))
        step = 2 * rates_t + (shepard_t / every if every else 0.0)
        rows.append({"terms": name, "particles": n, "rates_ns_per_particle": 1e9 * rates_t / n,
                     "ns_per_particle_step": 1e9 * step / n})
    return rows


def _pair_terms(real):
    """The pair loop's arithmetic with every pair term in the floating type `real` (positions stay float64 and
    their differences are rounded to `real`): the cubic-spline kernel with the Thomas & Couchman gradient,
    continuity, pressure, artificial viscosity, the tensile term (n = 4) and XSPH, as `sph.scheme.make_rates` has
    them, without walls and the optional terms. For `precision_costs` only: each constant is cast to `real`,
    since Numba would promote a float32 expression with a Python float literal to float64."""
    import numpy as np
    from numba import njit, prange

    from sph.kernel import SIGMA_2D

    half, one, two, three, zero = real(0.5), real(1.0), real(2.0), real(3.0), real(0.0)
    quarter, three_quarters, two_thirds, sigma = real(0.25), real(0.75), real(2.0 / 3.0), real(SIGMA_2D)

    @njit(parallel=True, fastmath=True, error_model="numpy")
    def rates(x, y, u, v, rho, nbr, count, consts, ax, ay, drho, xu, xv):
        h, m, rho0, c0, b, alpha, eta2, t_eps, w_dr, x_eps = consts
        s = sigma / (h * h)
        held = -sigma / (h * h * h)
        for i in prange(x.shape[0]):
            xi, yi, ui, vi, ri = x[i], y[i], u[i], v[i], rho[i]
            inv_i = one / ri
            q_i = ri / rho0
            q2_i = q_i * q_i
            pr_i = b * (q2_i * q2_i * q2_i * q_i - one) * inv_i * inv_i
            c_i = c0 * q_i * q2_i
            tr_i = t_eps * pr_i if pr_i >= zero else -t_eps * pr_i
            fx = zero
            fy = zero
            dr_ = zero
            sx = zero
            sy = zero
            for k in range(count[i]):
                j = nbr[i, k]
                dx = real(xi - x[j])
                dy = real(yi - y[j])
                r2 = dx * dx + dy * dy
                r = np.sqrt(r2)
                q = r / h
                a = max(two - q, zero)
                bq = max(one - q, zero)
                wij = s * (quarter * a * a * a - bq * bq * bq)
                dwij = held if r < two_thirds * h else s / h * (three * bq * bq - three_quarters * a * a)
                rj = rho[j]
                inv_j = one / rj
                q_j = rj / rho0
                q2_j = q_j * q_j
                pr_j = b * (q2_j * q2_j * q2_j * q_j - one) * inv_j * inv_j
                rho_ij = half * (ri + rj)
                e = r2 + eta2
                inv = one / (r * e * rho_ij)
                dwr = dwij * inv * e * rho_ij
                gx = dwr * dx
                gy = dwr * dy
                du = ui - u[j]
                dv = vi - v[j]
                dr_ += m * (du * gx + dv * gy)
                mu = h * (du * dx + dv * dy) * inv * r * rho_ij
                visc = -alpha * half * (c_i + c0 * q_j * q2_j) * mu * inv * r * e
                tr_j = t_eps * pr_j if pr_j >= zero else -t_eps * pr_j
                f = wij / w_dr
                f2 = f * f
                coef = pr_i + pr_j + (visc if mu < zero else zero) + (tr_i + tr_j) * f2 * f2
                sx -= x_eps * m * inv_j * du * wij
                sy -= x_eps * m * inv_j * dv * wij
                fx -= m * coef * gx
                fy -= m * coef * gy
            ax[i] = fx
            ay[i] = fy
            drho[i] = dr_
            xu[i] = ui + sx
            xv[i] = vi + sy
    return rates


def precision_costs(dr: float, rounds: int) -> list[dict]:
    """The pair terms in float64 and float32 (`_pair_terms`) and the solver's own float64 pair loop, timed on one
    collapse state after 50 steps as `term_costs` times its variants (called in a child process): per particle
    and evaluation, and the largest difference of each loop's x acceleration from the float64 `_pair_terms` one,
    relative to the largest."""
    import time

    import numpy as np

    from sph.config import SPHSettings
    from sph.geometry import Geometry
    from sph.simulate import Problem, Solver

    ref = Solver(Problem(Geometry(*COLLAPSE), SPHSettings(dr=dr, vtk=False), 1.0, (1.0,)))
    ref.set_gate("none")
    for _ in range(50):
        ref.advance(1.0)
    n, c, b = ref.x.size, ref.consts, ref._buf
    loops, out = {}, {}
    for real in (np.float64, np.float32):
        consts = tuple(real(v) for v in (c.h, c.mass, c.rho0, c.c0, c.b, c.alpha, c.eta2, c.tensile_eps, c.w_dr,
                                         c.xsph_eps))
        fields = (ref.x, ref.y) + tuple(a.astype(real) for a in (ref.u, ref.v, ref.rho))
        buffers = tuple(np.zeros(n, real) for _ in range(5))
        loops[real.__name__] = lambda fn=_pair_terms(real), a=fields + (ref._nbr, ref._count, consts) + buffers: fn(*a)
        out[real.__name__] = buffers[0]
    state = (ref.x, ref.y, ref.u, ref.v, ref.rho, n, ref._nbr, ref._count, np.zeros((0, 4)), c.as_tuple())
    loops["solver (float64)"] = lambda: ref.rates_fn(*state, b["ax"], b["ay"], b["drho"], b["xu"], b["xv"], b["mu"],
                                                     ref._nnb)
    out["solver (float64)"] = b["ax"]
    times = {k: [] for k in loops}
    for fn in loops.values():
        fn()  # compile
    for _ in range(rounds):
        for name, fn in loops.items():
            t0 = time.perf_counter()
            for _ in range(10):
                fn()
            times[name].append((time.perf_counter() - t0) / 10)
    exact = out["float64"].astype(np.float64)  # x accelerations: the solver's y ones hold gravity too
    scale = np.abs(exact).max()
    return [{"loop": name, "particles": n, "rates_ns_per_particle": 1e9 * float(np.median(t)) / n,
             "max_force_difference": float(np.abs(out[name].astype(np.float64) - exact).max() / scale)}
            for name, t in times.items()]


def profile_step(dr: float, flow_time: float, geometry=COLLAPSE, overrides=None) -> list[dict]:
    """Wall seconds of each kernel of the step over one run (called in a child process): every kernel that
    `sph.simulate` calls is wrapped in a timer, and so is the reordering of the particles (`Solver._sort`, less
    the list build inside it); the rest is the Python of the step loop."""
    import time

    import sph.simulate as sim
    from sph.config import SPHSettings
    from sph.geometry import Geometry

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

    parts = {"bin_particles": "cell binning", "build_neighbour_list": "neighbour list", "_predict": "predictor",
             "_correct": "corrector", "_largest_rates": "time step", "shepard_filter": "Shepard filter",
             "_first_bad": "guards after a Shepard filter (else in the corrector)",
             "spread_activity": "activity update", "relative_reach": "list check (relative displacements)"}
    geo = Geometry(*geometry)
    overrides = overrides or {}
    for warm in (True, False):
        spent.clear()
        calls.clear()
        saved = {k: getattr(sim, k) for k in parts}
        for k, name in parts.items():
            setattr(sim, k, timed(name, saved[k]))
        try:
            settings = SPHSettings(dr=geo.h0 / 20 if warm else dr, vtk=False, **overrides)
            solver = sim.Solver(sim.Problem(geo, settings, flow_time, (flow_time,)))
            solver.rates_fn = timed("pair loop (rates)", solver.rates_fn)
            sort = solver._sort

            def reorder():
                t0, listed = time.perf_counter(), spent.get("neighbour list", 0.0) + spent.get("cell binning", 0.0)
                sort()
                inner = spent.get("neighbour list", 0.0) + spent.get("cell binning", 0.0) - listed
                spent["reordering"] = spent.get("reordering", 0.0) + time.perf_counter() - t0 - inner
                calls["reordering"] = calls.get("reordering", 0) + 1
            solver._sort = reorder
            solver.set_gate("none")
            solver.start_activity()
            t0 = time.perf_counter()
            while solver.t < flow_time and not (warm and solver.step > 41):
                solver.advance(flow_time)
            wall = time.perf_counter() - t0
        finally:
            for k, fn in saved.items():
                setattr(sim, k, fn)
    rows = [{"part": k, "wall_s": v, "share": v / wall, "calls_per_step": calls[k] / solver.step}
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
    parser.add_argument("--tables", nargs="*", default=["speed", "terms", "activity", "profile", "precision"])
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
    if "precision" in args.tables:
        _precision(args, out.with_name(out.stem + "_precision.json"))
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


def _precision(args, out: Path):
    rows = _child(1, "precision_costs", CASES["dr0.015"], max(8 * args.repeat, 40))
    base = next(r["rates_ns_per_particle"] for r in rows if r["loop"] == "float64")
    for r in rows:
        r["ratio_to_float64"] = r["rates_ns_per_particle"] / base
        print(f"{r['loop']:18s} {r['rates_ns_per_particle']:6.1f} ns per particle and evaluation, ratio "
              f"{r['ratio_to_float64']:.3f}, largest force difference {r['max_force_difference']:.1e}", flush=True)
    _write(out, rows)


if __name__ == "__main__":
    sys.exit(main())
