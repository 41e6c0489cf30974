"""The CUDA backend's bench of whole runs (`make bench-gpu`, one call on a machine with a GPU): reports/bench/
sph_cuda.json, naming the device.

- the classic collapse (a 1 m x 2 m column in a 4 m x 3 m tank) at 64, 128 and 256 layers, 0.2 s of flow, on the
  GPU and on the CPU backend with all of the machine's cores (the baseline, in the same call);
- the section-5 channel (sec5_channel_h1_3: h1 = 3 m, dr = 0.2 m, the scene's dt, alpha and delta-SPH): 2.5 s of
  flow on the CPU backend with activity tracking (the scene's way) and without (the answer to compare with), and
  on the GPU, which integrates every particle (it refuses activity tracking); then the whole 50 s on the GPU
  when its 2.5 s rate says it ends within --max-gpu-s.

Each run goes through `sph.simulate.simulate` (frames, guards and all) in a process of its own, after a short run
that compiles its kernels; a record holds particles, steps, wall seconds, particle-steps per second and, for each
pair of runs, how far the two backends' answers are apart (`agreement`). The targets (issue 24): the 256-layer
collapse >= 30 x the 2-core rate in reports/bench/sph.json (dr0.0075, 2 threads: the nearest size), and the whole
section-5 run in <= 180 s; the answers within AGREE_DR (`agrees`; the section-5 window against the untracked CPU
run, activity tracking being a change of the answer).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

COLLAPSE = (4.0, 3.0, 1.0, 2.0, 0.0)  # Geometry(length, height, gate_x, h0, h1)
LAYERS = (64, 128, 256)
SEC5 = (2000.0, 14.0, 1000.0, 10.0, 3.0)
SEC5_SETTINGS = {"dt": 0.0004, "alpha": 0.1, "density_diffusion": 0.1}  # scenes/sec5_channel_h1_3.toml
SEC5_SHORT, SEC5_END, SEC5_DR = 2.5, 50.0, 0.2
TARGET_COLLAPSE_RATIO, TARGET_SEC5_S = 30.0, 180.0
# Agreement of the two backends' whole runs: fronts and free surfaces within AGREE_DR dr, the reservoir water's
# share of each column within AGREE_DR. Measured on the CPU: a start 1e-15 m off parts the runs by 5e-14 dr (front)
# and 1e-13 dr (surface) after 0.2 s of the collapse and of a wet bed (1100 and 4000 steps); the backends' rounding
# differs at that scale, so this leaves room for its growth, and a wrong term would show far above it.
AGREE_DR = 1e-3


def agrees(a: dict) -> bool:
    """Whether an `agreement` is within AGREE_DR."""
    return max(a["front_diff_over_dr"], a["surface_max_diff_over_dr"], a["reservoir_share_mean_diff"]) <= AGREE_DR


def whole_run(geometry, dr: float, flow_time: float, overrides: dict, folder: str | Path, outputs: int = 4) -> dict:
    """One run of `simulate` to flow_time with `outputs` frames into `folder`, after a 20-step run of the same
    settings at dr = h0 / 8 that compiles the kernels: its outcome, size, steps and wall seconds."""
    from sph.config import SPHSettings
    from sph.geometry import Geometry
    from sph.simulate import Problem, make_solver, simulate

    geo = Geometry(*geometry)
    warm = make_solver(Problem(geo, SPHSettings(dr=geo.h0 / 8, vtk=False, shepard_every=10, **overrides), 1.0,
                               (1.0,)))
    warm.set_gate("none")
    warm.start_activity()
    for _ in range(20):
        warm.advance(1.0)
    settings = SPHSettings(dr=dr, vtk=False, checkpoint_every_s=0.0, **overrides)
    times = tuple(float(t) for t in np.linspace(flow_time / outputs, flow_time, outputs))
    r = simulate(Problem(geo, settings, flow_time, times), Path(folder))
    return {"status": r.status, "reason": r.reason, "particles": r.particles, "steps": r.steps, "t": r.t,
            "wall_s": r.wall_s, "particle_steps_per_s": r.particles * r.steps / r.wall_s,
            "interactions": r.interactions, "activity": r.activity, "worst": r.worst}


def agreement(a: Path, b: Path, dr: float) -> dict:
    """How far the last frames of two runs (folders a and b) are apart: the fronts (largest x), the free surfaces
    (highest particle of each column of width 4 dr, mean over the columns both fill) and the interfaces (the
    reservoir water's share of each column, mean over those columns), in dr and shares."""
    frames = [sorted((f / "frames").glob("frame_*.npz"))[-1] for f in (a, b)]
    data = [dict(np.load(f)) for f in frames]
    width = 4.0 * dr
    top = max(float(d["x"].max()) for d in data)
    edges = np.arange(0.0, top + width, width)
    surfaces, shares = [], []
    for d in data:
        col = np.digitize(d["x"], edges)
        count = np.bincount(col, minlength=edges.size + 1).astype(float)
        high = np.full(edges.size + 1, np.nan)
        np.fmax.at(high, col, d["y"])
        surfaces.append(high)
        shares.append(np.bincount(col, weights=(d["body"] == 0).astype(float), minlength=edges.size + 1)
                      / np.maximum(count, 1.0))
    both = np.isfinite(surfaces[0]) & np.isfinite(surfaces[1])
    return {"t": float(data[0]["t"]), "front_diff_over_dr": abs(float(data[0]["x"].max() - data[1]["x"].max())) / dr,
            "surface_mean_diff_over_dr": float(np.abs(surfaces[0] - surfaces[1])[both].mean()) / dr,
            "surface_max_diff_over_dr": float(np.abs(surfaces[0] - surfaces[1])[both].max()) / dr,
            "reservoir_share_mean_diff": float(np.abs(shares[0] - shares[1])[both].mean())}


def _child(call: str, *args, threads: int | None = None):
    """`sph.bench_cuda.<call>(*args)` in a process of its own (its own Numba threads); its JSON result."""
    env = dict(os.environ, **({"NUMBA_NUM_THREADS": str(threads)} if threads else {}))
    code = f"import json, sph.bench_cuda as b; print(json.dumps(b.{call}(*{args!r})))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(f"{call}{args}: {out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def device() -> dict:
    """The GPU and the machine the bench ran on."""
    from numba import cuda
    gpu = cuda.get_current_device()
    smi = subprocess.run(["nvidia-smi", "--query-gpu=name,memory.total,driver_version", "--format=csv,noheader"],
                         capture_output=True, text=True) if shutil.which("nvidia-smi") else None
    import numba_cuda
    name = getattr(gpu, "name", "numba's CUDA simulator")  # the simulator's device has none
    return {"gpu": name.decode() if isinstance(name, bytes) else str(name),
            "compute_capability": list(gpu.compute_capability), "nvidia_smi": smi.stdout.strip() if smi else "",
            "cpu_cores": os.cpu_count(), "cpu": platform.processor() or platform.machine(),
            "numba_cuda": getattr(numba_cuda, "__version__", "?")}


def _two_core_rate() -> float:
    """The 2-thread collapse rate at dr0.0075 in reports/bench/sph.json (`make bench` on the 2-core machine)."""
    rows = json.loads(Path("reports/bench/sph.json").read_text())
    return next(r["particle_steps_per_s"] for r in rows if r["case"] == "dr0.0075" and r["threads"] == 2)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="reports/bench/sph_cuda.json")
    parser.add_argument("--flow-time", type=float, default=0.2, help="collapse: seconds of flow")
    parser.add_argument("--layers", nargs="*", type=int, default=list(LAYERS))
    parser.add_argument("--max-gpu-s", type=float, default=200.0,
                        help="run the whole section-5 channel on the GPU when its 2.5 s rate projects below this")
    parser.add_argument("--no-sec5", action="store_true")
    args = parser.parse_args(argv)
    record: dict = {"device": _child("device"), "two_core_rate": _two_core_rate(), "collapse": [], "sec5": []}
    cores = record["device"]["cpu_cores"]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)

    def save():
        out.write_text(json.dumps(record, indent=2) + "\n")
        print(f"wrote {out}", flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        for layers in args.layers:
            dr = COLLAPSE[3] / layers
            runs = {b: _child("whole_run", COLLAPSE, dr, args.flow_time, {"backend": b}, f"{tmp}/c{layers}{b}",
                              threads=cores if b == "cpu" else None) for b in ("cpu", "cuda")}
            row = {"layers": layers, "dr": dr, "flow_time": args.flow_time, **{b: r for b, r in runs.items()},
                   "gpu_over_cpu": runs["cuda"]["particle_steps_per_s"] / runs["cpu"]["particle_steps_per_s"],
                   "gpu_over_two_core": runs["cuda"]["particle_steps_per_s"] / record["two_core_rate"],
                   "agreement": agreement(Path(tmp) / f"c{layers}cpu", Path(tmp) / f"c{layers}cuda", dr)}
            row["agrees"] = agrees(row["agreement"])
            record["collapse"].append(row)
            print(f"collapse {layers} layers: {runs['cuda']['particles']} particles, cpu ({cores} threads) "
                  f"{runs['cpu']['wall_s']:.1f} s, gpu {runs['cuda']['wall_s']:.1f} s, gpu/cpu "
                  f"{row['gpu_over_cpu']:.1f}, gpu/2-core {row['gpu_over_two_core']:.1f}, {row['agreement']}",
                  flush=True)
            save()
        if not args.no_sec5:
            short = {"cpu tracked": {**SEC5_SETTINGS, "backend": "cpu", "activity": True},
                     "cpu": {**SEC5_SETTINGS, "backend": "cpu"}, "cuda": {**SEC5_SETTINGS, "backend": "cuda"}}
            runs = {b: _child("whole_run", SEC5, SEC5_DR, SEC5_SHORT, o, f"{tmp}/s5{b.replace(' ', '_')}", 1,
                              threads=None if b == "cuda" else cores) for b, o in short.items()}
            row = {"case": f"sec5 h1=3 dr={SEC5_DR} {SEC5_SHORT}s", **runs,
                   "agreement": agreement(Path(tmp) / "s5cpu", Path(tmp) / "s5cuda", SEC5_DR),
                   "agreement_with_tracked_cpu": agreement(Path(tmp) / "s5cpu_tracked", Path(tmp) / "s5cuda",
                                                           SEC5_DR)}
            row["agrees"] = agrees(row["agreement"])
            record["sec5"].append(row)
            print(f"sec5 {SEC5_SHORT} s: cpu ({cores} threads) tracked {runs['cpu tracked']['wall_s']:.1f} s, "
                  f"untracked {runs['cpu']['wall_s']:.1f} s, gpu {runs['cuda']['wall_s']:.1f} s, {row['agreement']}",
                  flush=True)
            save()
            projected = runs["cuda"]["wall_s"] * SEC5_END / SEC5_SHORT
            if projected <= args.max_gpu_s:
                full = _child("whole_run", SEC5, SEC5_DR, SEC5_END, short["cuda"], f"{tmp}/s5full", 20)
                record["sec5"].append({"case": f"sec5 h1=3 dr={SEC5_DR} {SEC5_END}s", "cuda": full,
                                       "target_s": TARGET_SEC5_S, "met": full["wall_s"] <= TARGET_SEC5_S})
                print(f"sec5 {SEC5_END} s on the gpu: {full['wall_s']:.1f} s (target {TARGET_SEC5_S} s)", flush=True)
            else:
                record["sec5"].append({"case": f"sec5 h1=3 dr={SEC5_DR} {SEC5_END}s", "skipped": (
                    f"projected {projected:.0f} s from the {SEC5_SHORT} s run, above --max-gpu-s")})
            save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
