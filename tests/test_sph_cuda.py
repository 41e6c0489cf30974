"""The CUDA backend (`sph.backend = "cuda"`, sph/cuda): every kernel on numba's CUDA simulator against the CPU
backend, the kernels compiled for a Hopper GPU where NVVM is found, the refusals, and whole runs on a real GPU
(marked gpu, skipped without one).

The simulator cases run in a child process (tests/cuda_sim.py with NUMBA_ENABLE_CUDASIM=1): numba picks the
simulator or the driver once, when numba.cuda is first imported, so setting the variable in this process would
either come too late or hold for every later test, the gpu ones included. What they assert, after 8 to 12 steps of
60 to 100 particles: positions within 1e-12 dr, velocities within 1e-12 sqrt(g h0) and densities within 1e-12
rho0 of the CPU backend's (measured: 6e-17 m, 1e-14 m/s, 6e-13 kg/m3; the sums run in another order, see
sph/cuda/solver.py), the same step count, time and pair count; a CUDA run resumed from its checkpoint bit for bit
equal to the run that went on, and a CPU run resumed from that checkpoint within the same tolerance.
"""
import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sph.config import SPHSettings, backend_refusals
from sph.geometry import Geometry
from sph.problem import Problem

ROOT = Path(__file__).resolve().parents[1]
HAVE_NUMBA_CUDA = importlib.util.find_spec("numba_cuda") is not None
needs_numba_cuda = pytest.mark.skipif(not HAVE_NUMBA_CUDA, reason="numba-cuda is not installed (pip install "
                                      "numba-cuda; it is a dependency of the project)")
TOL = 1e-12  # relative to dr, sqrt(g h0) and rho0


def _child(script: str, **env) -> str:
    out = subprocess.run([sys.executable, script], cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "PYTHONPATH": str(ROOT), **env})
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def sim():
    """The measurements of tests/cuda_sim.py on the simulator (about a minute)."""
    if not HAVE_NUMBA_CUDA:
        pytest.skip("numba-cuda is not installed")
    return json.loads(_child("tests/cuda_sim.py", NUMBA_ENABLE_CUDASIM="1"))


@needs_numba_cuda
def test_the_device_cell_list_and_reordering_are_the_cpu_counting_sort(sim):
    cells = sim["cells"]
    assert cells["cell_equal"] and cells["start_equal"] and cells["order_equal"] and cells["reordered"]
    assert cells["outside"] == "particle 7 left the tank at (-1, 0.3435) m"


@needs_numba_cuda
@pytest.mark.parametrize("case", ["collapse", "wet bed, lifted gate"])
def test_a_run_on_the_simulator_agrees_with_the_cpu_backend_to_rounding(sim, case):
    r = sim[case]
    g, h0 = 9.81, {"collapse": 0.3, "wet bed, lifted gate": 0.2}[case]
    scale = {"x": r["dr"], "y": r["dr"], "u": math.sqrt(g * h0), "v": math.sqrt(g * h0), "rho": 1000.0}
    assert r["steps"][0] == r["steps"][1] and r["t"][0] == r["t"][1]
    assert r["interactions"][0] == r["interactions"][1] > 0
    for field, diff in r["diff"].items():
        assert diff <= TOL * scale[field], (field, diff)
    for key, value in r["worst"][0].items():
        assert r["worst"][1][key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
    assert all(d == 0.0 for d in r["resumed_cuda_diff"].values()), r["resumed_cuda_diff"]
    for field, diff in r["resumed_cpu_diff"].items():
        assert diff <= TOL * scale[field], (field, diff)


@needs_numba_cuda
def test_a_failed_guard_reads_the_same_on_both_backends(sim):
    assert sim["guard"]["cpu"].startswith("particle 1 at (") and ": density " in sim["guard"]["cpu"]
    assert sim["guard"]["cuda"] == sim["guard"]["cpu"]


def _nvvm_found() -> bool:
    try:
        from cuda.pathfinder import load_nvidia_dynamic_lib
        load_nvidia_dynamic_lib("nvvm")
        load_nvidia_dynamic_lib("nvrtc")
        return True
    except Exception:  # not installed, or not where cuda.pathfinder looks (CUDA_HOME, site-packages)
        return False


@needs_numba_cuda
@pytest.mark.skipif(not HAVE_NUMBA_CUDA or not _nvvm_found(),
                    reason="NVVM is not found (a CUDA toolkit, or pip install nvidia-nvvm nvidia-cuda-nvrtc): the "
                    "kernels cannot be compiled for a GPU here")
def test_every_kernel_compiles_for_an_h100():
    """The simulator runs the kernels as Python; this compiles them as the GPU would (PTX for sm_90), no GPU
    needed."""
    names = json.loads(_child("tests/cuda_ptx.py"))
    assert len(names) == 15, names


def test_an_unknown_backend_is_refused_naming_the_key():
    with pytest.raises(ValueError, match=r"sph.backend = 'gpu' is not one of 'cpu', 'cuda'"):
        SPHSettings(backend="gpu")


@needs_numba_cuda
def test_what_the_cuda_backend_cannot_run_is_refused_naming_key_and_value():
    from sph.simulate import make_solver
    s = SPHSettings(dr=0.025, backend="cuda", activity=True, settle=True)
    assert [(k, v) for k, v, _ in backend_refusals(s)] == [("sph.activity", True), ("sph.settle", True)]
    assert backend_refusals(SPHSettings(activity=True)) == []
    with pytest.raises(ValueError, match=r"sph.activity = True: runs on the CPU backend only"):
        make_solver(Problem(Geometry(0.5, 0.4, 0.15, 0.3, 0.0), s, 1.0, (1.0,)))


@pytest.mark.parametrize("table, message", [
    ('backend = "gpu"', "key 'sph.backend' = 'gpu': must be one of 'cpu', 'cuda'"),
    ('backend = "cuda"\nactivity = true', "key 'sph.activity' = True: runs on the CPU backend only")])
def test_a_scene_asking_the_backend_for_what_it_cannot_run_is_refused(tmp_path, table, message):
    from comparisons.scene import SceneError, load_scene
    text = (ROOT / "scenes/sec3_dry_bed.toml").read_text().replace("[sph]\n", f"[sph]\n{table}\n")
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(SceneError, match=message):
        load_scene(tmp_path / "s.toml")


def test_a_cpu_run_never_imports_numba_cuda():
    code = ("import sys, tempfile; from pathlib import Path; from sph.config import SPHSettings; "
            "from sph.geometry import Geometry; from sph.simulate import Problem, simulate; "
            "r = simulate(Problem(Geometry(0.5, 0.4, 0.15, 0.3, 0.0), SPHSettings(dr=0.05, vtk=False), 0.002, "
            "(0.002,)), Path(tempfile.mkdtemp())); assert r.status == 'ok', r.reason; "
            "print(sorted(m for m in sys.modules if m.startswith(('numba.cuda', 'numba_cuda'))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[]"


# --- on a real GPU ------------------------------------------------------------------------------------------------
def _gpu() -> bool:
    if not HAVE_NUMBA_CUDA or os.environ.get("NUMBA_ENABLE_CUDASIM") == "1":
        return False
    from numba import cuda
    return cuda.is_available()


GPU_CASES = {  # name: (geometry, dr, flow time, settings): smoke-sized scenes, about 2000 steps each
    "collapse": ((4.0, 3.0, 1.0, 2.0, 0.0), 2.0 / 32, 0.2, {}),
    "wet bed, delta-SPH, fixed step": ((2.0, 1.0, 0.5, 0.4, 0.08), 0.02, 0.2,
                                       {"alpha": 0.1, "density_diffusion": 0.1, "dt": 5e-5}),
}


@pytest.mark.gpu
@pytest.mark.skipif(not _gpu(), reason="no CUDA GPU (with its driver) is available here")
@pytest.mark.parametrize("case", list(GPU_CASES))
def test_a_whole_run_on_the_gpu_agrees_with_the_cpu(tmp_path, case):
    """A whole run through `simulate` on each backend: the fronts (largest x) and the free surfaces (highest
    particle of each 4 dr column) within 1e-3 dr and the reservoir water's share of each column within 1e-3 at the
    end (`sph.bench_cuda.AGREE_DR`: on the CPU, a start 1e-15 m off parts these runs by about 1e-13 dr)."""
    from sph.bench_cuda import AGREE_DR, agreement, whole_run
    geometry, dr, flow_time, settings = GPU_CASES[case]
    runs = {b: whole_run(geometry, dr, flow_time, {**settings, "backend": b}, tmp_path / b) for b in ("cpu", "cuda")}
    assert all(r["status"] == "ok" for r in runs.values()), runs
    assert runs["cpu"]["particles"] == runs["cuda"]["particles"]
    agree = agreement(tmp_path / "cpu", tmp_path / "cuda", dr)
    assert agree["front_diff_over_dr"] <= AGREE_DR, agree
    assert agree["surface_max_diff_over_dr"] <= AGREE_DR, agree
    assert agree["reservoir_share_mean_diff"] <= AGREE_DR, agree
