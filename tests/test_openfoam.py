"""interFoam cases run for real on small tanks: the generated mesh and initial water, conservation,
boundedness, the front against the shallow-water solution, the water-body tracers, MPI, and the ways a run
can fail. Tank 4 m x 1.5 m, h0 = 1 m at gate_x = 1 m, 0.05 m cells (2400 cells), under 0.5 s of flow."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from comparisons.contract import COLUMNS, read_run
from comparisons.extract import front_from_profile
from comparisons.interfaces import shapes
from comparisons.adapters.base import RunOptions
from comparisons.runs import run_scene
from comparisons.scene import load_scene
from openfoam_cases.case import TRACERS, CaseError, DamBreakCase, write_case
from openfoam_cases.config import FoamSettings
from openfoam_cases.reader import CaseFields, depth, water_volume
from openfoam_cases.runner import (FoamNotFound, foam_environment, last_complete_time, reconstructed_copy,
                                   restart_precision, restart_time, resume_problem, resume_ranks, run_case)
from conftest import HAVE_FOAM, NO_FOAM
from swe import DamBreak


def foam(test):
    """Mark a test as needing OpenFOAM, and skip it (saying how to install) when interFoam is missing."""
    return pytest.mark.openfoam(pytest.mark.skipif(not HAVE_FOAM, reason=NO_FOAM)(test))


L, H, GATE, H0, CELL = 4.0, 1.5, 1.0, 1.0, 0.05
T_STAR = math.sqrt(H0 / 9.81)  # time scale of the column's collapse, sqrt(h0/g) = 0.32 s


def small_case(h1=0.0, end_time=0.4, **kw) -> DamBreakCase:
    kw.setdefault("settings", FoamSettings(cell=CELL))
    return DamBreakCase(L, H, GATE, H0, h1, end_time, samples=round(end_time / 0.05), **kw)


def swe_front(h1: float, t: float) -> float:
    """The shallow-water front by the harness's definition (the 2 % of h0 level above h1), on a fine grid.
    For a dry bed this is x0 + (2 - 3 sqrt(0.02)) sqrt(g h0) t, 21 % behind Ritter's tip x0 + 2 sqrt(g h0) t,
    where the depth is zero and no threshold can see it; for a wet bed it is the bore, DamBreak.front(t)."""
    x = np.linspace(0.0, L, 40001)
    return front_from_profile(x, DamBreak(H0, h1, GATE).depth(x, t), H0, h1)


def fronts(res: CaseFields, h1: float) -> np.ndarray:
    return np.array([front_from_profile(res.grid.x, depth(res.frame(t).alpha, res.grid.dy), H0, h1)
                     for t in res.times])


# ---------------------------------------------------------------------------------- checks before any run

def test_bad_parameters_are_all_reported_before_anything_runs(tmp_path):
    with pytest.raises(CaseError) as err:
        DamBreakCase(4.0, 1.5, 5.0, 2.0, 0.0, 1.0, (0.5, 0.2), settings=FoamSettings(max_co=0.0, ranks=0))
    text = str(err.value)
    for words in ("gate_x = 5.0", "h0 = 2.0", "output_times", "settings.max_co = 0.0: must be > 0",
                  "settings.ranks = 0: must be >= 1"):
        assert words in text
    assert not list(tmp_path.iterdir())
    with pytest.raises(CaseError, match="not built"):
        small_case(h1=0.1, tracer=True, settings=FoamSettings(cell=CELL, interface="multiphase"))
    with pytest.raises(CaseError, match="needs tail water"):
        small_case(tracer=True)
    with pytest.raises(CaseError, match="cells across h0"):
        small_case(settings=FoamSettings(cell=0.5))


def test_segments_end_on_every_output_time():
    case = small_case(h1=0.1, end_time=0.5, output_times=(0.0517, 0.1035, 0.5))
    segs = case.segments()
    assert [s[1] for s in segs] == [0.0517, 0.1035, 0.5]
    assert [s[0] for s in segs[1:]] == [0.0517, 0.1035]
    for start, end, interval in segs:  # each segment holds a whole number of write intervals
        n = (end - start) / interval
        assert abs(n - round(n)) < 1e-9 and n >= 1


# ---------------------------------------------------------------------------------- the generated case

@foam
def test_mesh_passes_checkmesh_and_holds_the_exact_initial_water(tmp_path):
    # h0, h1 and gate_x fall inside cells on purpose: the fractions are exact overlaps, not snapped
    h0, h1, gate = 0.97, 0.13, 1.01
    case = DamBreakCase(L, H, gate, h0, h1, 0.1, tracer=True, settings=FoamSettings(cell=CELL))
    write_case(case, tmp_path)
    env = foam_environment()
    for args in (["blockMesh"], ["checkMesh"], ["postProcess", "-func", "writeCellCentres", "-time", "0"]):
        out = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stdout[-2000:]
        if args[0] == "checkMesh":
            assert "Mesh OK." in out.stdout
            assert f"cells:            {case.cells}" in out.stdout
    assert (tmp_path / "case.foam").exists()
    res = CaseFields(tmp_path)
    g, f = res.grid, res.frame(0.0)
    assert g.shape == (30, 80) and g.dx == pytest.approx(CELL) and g.dy == pytest.approx(CELL)
    assert water_volume(f.alpha, g.dx, g.dy) == pytest.approx(h0 * gate + h1 * (L - gate), rel=1e-12)
    res_body, tail_body = (water_volume(f.tracers[n], g.dx, g.dy) for n in TRACERS)
    assert res_body == pytest.approx(h0 * gate, rel=1e-12)
    assert tail_body == pytest.approx(h1 * (L - gate), rel=1e-12)
    eta = depth(f.alpha, g.dy)
    np.testing.assert_allclose(eta[g.x < gate - CELL], h0, rtol=1e-12)
    np.testing.assert_allclose(eta[g.x > gate + CELL], h1, rtol=1e-12)
    assert f.alpha.min() >= 0.0 and f.alpha.max() <= 1.0


# ---------------------------------------------------------------------------------- runs

@pytest.fixture(scope="module")
def dry_runs(tmp_path_factory):
    """The dry bed run serially and on two MPI ranks (0.4 s: the front stays clear of the far wall)."""
    if not HAVE_FOAM:
        pytest.skip(NO_FOAM)
    root = tmp_path_factory.mktemp("dry")
    case = small_case(output_times=(0.2, 0.4))  # two segments: the second restarts from 0.2 s
    serial = run_case(case, root / "serial", progress=False)
    parallel = run_case(case, root / "ranks2", ranks=2, progress=False)
    return case, (serial, CaseFields(root / "serial")), (parallel, CaseFields(root / "ranks2"))


@foam
def test_dry_bed_conserves_water_stays_bounded_and_lags_ritter_by_the_collapse_time(dry_runs):
    case, (result, res), _ = dry_runs
    assert result.status == "ok", result.reason
    assert result.steps > 20 and result.cells == 2400
    assert result.max_courant < 1.5 * case.settings.max_co
    # MULES keeps alpha in [0, 1]; with 15 limiter iterations, to 1e-6 at every step of the log
    assert result.alpha_min > -1e-6 and result.alpha_max < 1 + 1e-6
    v0 = H0 * GATE
    for t in res.times:
        assert water_volume(res.frame(t).alpha, res.grid.dx, res.grid.dy) == pytest.approx(v0, rel=1e-3)
    # The shallow-water front assumes hydrostatic pressure from t = 0; the real column first has to fall
    # (vertical acceleration ~ g over the collapse time sqrt(h0/g)), so the VOF front runs behind it. It must
    # never lead it by more than a cell, and trail no more than half a collapse time: the front reached by
    # the shallow-water solution at t - 0.5 sqrt(h0/g). (Measured: 0.42 sqrt(h0/g) behind at t = 0.4 s, and the
    # same with 0.025 m cells, so the lag is physics, not resolution.)
    x_front = fronts(res, 0.0)
    for t, x in zip(res.times, x_front):
        if t < 0.1:
            continue
        assert x <= swe_front(0.0, t) + CELL
        assert x >= swe_front(0.0, t - 0.5 * T_STAR)
    assert res.times[-1] == pytest.approx(0.4)


@foam
def test_two_ranks_give_the_serial_front_within_one_cell(dry_runs):
    _, (serial, res1), (parallel, res2) = dry_runs
    assert parallel.status == "ok", parallel.reason
    assert parallel.ranks == 2 and "log.decomposePar" in " ".join(parallel.logs)
    np.testing.assert_allclose(res2.times, res1.times)
    # the spec is one cell; measured 5e-6 m (the decomposed pressure solve converges to its tolerance)
    assert np.abs(fronts(res2, 0.0) - fronts(res1, 0.0)).max() <= 0.1 * CELL
    assert not list(Path(res2.folder).glob("processor*"))  # reconstructed, then removed


WET_SCENE = """
name = "small_wet"
source = "tests/test_openfoam.py"
[tank]
length = 4.0
height = 1.5
gate_x = 1.0
[water]
h0 = 1.0
h1 = 0.1
[output]
end_time = 0.5
times = [0.25, 0.5]
quantities = ["profile", "front", "interface", "velocity"]
front_samples = 20
probes = [[0.0, 0.0], [0.0, 0.5]]
[openfoam]
cell = 0.05
"""


@pytest.fixture(scope="module")
def wet_run(tmp_path_factory):
    """A wet-bed scene (h1/h0 = 0.1) run end to end through the harness."""
    if not HAVE_FOAM:
        pytest.skip(NO_FOAM)
    root = tmp_path_factory.mktemp("wet")
    (root / "small_wet.toml").write_text(WET_SCENE)
    scene = load_scene(root / "small_wet.toml")
    record = run_scene(scene, "openfoam", root / "out", RunOptions(progress=False))
    return scene, record, root / "out" / scene.name / "openfoam"


@foam
def test_wet_bed_scene_writes_the_contract(wet_run):
    scene, record, folder = wet_run
    assert record.status == "ok", record.reason
    rec, tables = read_run(folder, expect_version=record.code_version)
    assert set(tables) == {"fronts", "profiles", "share", "velocity", "pressure"}
    for name, table in tables.items():
        assert tuple(table.columns) == COLUMNS[name]
    assert rec.steps > 20 and rec.dof == 2400 and rec.notes["ranks"] == 1
    assert rec.solver_version.startswith("OpenFOAM OPENFOAM=")
    assert len(tables["fronts"]) == 21  # t = 0 and front_samples = 20 writes
    assert sorted(set(tables["profiles"].t)) == [0.25, 0.5] and rec.notes["output_time_error_s"] < 1e-9
    assert rec.notes["volume_rel_error"] < 1e-3
    assert rec.notes["alpha_min"] > -1e-6 and rec.notes["alpha_max"] < 1 + 1e-6
    # each written profile holds the water: sum eta dx = h0 gate_x + h1 (L - gate_x)
    v0 = 1.0 * 1.0 + 0.1 * 3.0
    for t, p in tables["profiles"].groupby("t"):
        assert p.eta.sum() * CELL == pytest.approx(v0, rel=1e-3)
    # the bore: no more than a cell ahead of Stoker's, no more than half a collapse time behind
    f = tables["fronts"]
    for t, x in zip(f.t, f.x_front):
        if t >= 0.1:
            assert swe_front(0.1, t - 0.5 * T_STAR) <= x <= swe_front(0.1, t) + CELL


LONG_RESERVOIR = """
name = "long_reservoir"
source = "tests/test_openfoam.py"
[tank]
length = 4.0
height = 1.0
gate_x = 3.0
[water]
h0 = 0.5
[output]
end_time = 0.3
times = [0.3]
front_samples = 7
probes = [[0.0, 0.1], [0.0, 0.25], [3.5, 0.3]]
[openfoam]
cell = 0.05
"""


@foam
def test_probes_at_the_back_wall_read_the_hydrostatic_pressure_until_the_long_wave_arrives(tmp_path):
    """A reservoir six depths long: the release's pressure drop decays upstream as exp(-pi x / 2 h0) (a factor
    1e-4 at the back wall), and the long wave reaches it at x0 / sqrt(g h0) = 1.35 s, so until a quarter of that
    the water there is at rest and p = rho g (h0 - y) at the probe (interpolated cell-point, on the wall itself; in a
    corner the point value mixes both walls' faces, so the probes are not there), to 0.5 % (measured: 0.1 %; by 0.6 s the drawdown ahead of the wave has lowered it by 0.6 %); a probe in
    the air reads (about) 0."""
    (tmp_path / "long.toml").write_text(LONG_RESERVOIR)
    scene = load_scene(tmp_path / "long.toml")
    record = run_scene(scene, "openfoam", tmp_path / "out", RunOptions(progress=False))
    assert record.status == "ok", record.reason
    _, tables = read_run(tmp_path / "out" / scene.name / "openfoam")
    p = tables["pressure"]
    assert sorted(set(p.probe)) == [0, 1, 2] and len(p) == 3 * scene.front_samples
    later = p[p.t > 0.0]
    for probe, y in ((0, 0.1), (1, 0.25)):
        expected = 1000.0 * 9.81 * (0.5 - y)
        assert np.abs(later[later.probe == probe].p / expected - 1).max() < 0.005
    assert np.abs(later[later.probe == 2].p).max() < 0.01 * 1000.0 * 9.81 * 0.5


@foam
def test_wet_bed_tracers_mark_the_two_bodies(wet_run):
    scene, record, folder = wet_run
    res = CaseFields(folder / "case")
    g = res.grid
    v_res, v_tail = 1.0 * 1.0, 0.1 * 3.0
    for t in res.times:
        f = res.frame(t)
        s_res, s_tail = (f.tracers[n] for n in TRACERS)
        # bounded01: MULES limits each tracer to [0, 1], but its bounded low-order flux is the mixture's phi
        # while the tracer moves with the water's alphaPhi0, so where the bore traps air a few cells of tail
        # water overshoot 1 (measured: at most 1.8e-3 in 18 cells, 2.8e-5 of the tail volume in excess)
        for s, volume in ((s_res, v_res), (s_tail, v_tail)):
            assert s.min() > -1e-6 and s.max() < 1.01
            assert water_volume(np.clip(s - 1, 0, None), g.dx, g.dy) < 1e-4 * volume
        c = f.label[f.alpha > 0.5]
        assert np.isfinite(c).all() and c.min() >= 0 and c.max() <= 1
        # scalarTransport is conservative: each body's tracer keeps its initial volume, and together they
        # hold the water (cell by cell they do not: see the report; the label c = s_res / (s_res + s_tail)
        # is what marks the bodies)
        assert water_volume(s_res, g.dx, g.dy) == pytest.approx(v_res, rel=1e-6)
        assert water_volume(s_tail, g.dx, g.dy) == pytest.approx(v_tail, rel=1e-6)
        assert water_volume(s_res + s_tail, g.dx, g.dy) == pytest.approx(water_volume(f.alpha, g.dx, g.dy),
                                                                         rel=1e-6)
    # the reservoir water by the label, alpha c, keeps its volume to 2 % (measured 0.95 % at 0.5 s: the
    # label smears over about a cell where the reservoir water rides over the tail water)
    assert record.notes["reservoir_volume_rel_error"] < 0.02
    # the interface's volume-equivalent contact (comparisons.interfaces) against Stoker's x0 + u2 t: in the
    # column's collapse (t sqrt(g / h0) = 0.8 and 1.6 here) it lags, by about 0.23 and 0.15 m measured, and
    # closes in: within 0.3 h0 of it at both times, and nearer at the later one
    _, tables = read_run(folder)
    contact = {round(s.t, 6): s.contact_x for s in shapes(tables["share"], scene.interface_bed_height)}
    assert sorted(contact) == [0.25, 0.5]
    u2 = DamBreak(1.0, 0.1, 1.0).u2
    lag = {t: 1.0 + u2 * t - x for t, x in contact.items()}
    assert 0.0 < lag[0.5] < lag[0.25] < 0.3
    # and it lies between the gate and the bore at both times
    fr = tables["fronts"].set_index("t").x_front
    for t in (0.25, 0.5):
        assert 1.0 < contact[t] < fr[t]


# ---------------------------------------------------------------------------------- failures

@foam
def test_missing_openfoam_is_a_clear_error(tmp_path, monkeypatch):
    with pytest.raises(FoamNotFound, match=r"interFoam not found on PATH \(/nonexistent\).*apt-get install openfoam"):
        run_case(small_case(), tmp_path / "case", env={"PATH": "/nonexistent"})
    assert not (tmp_path / "case").exists()  # nothing written, nothing run
    # through the harness: the run is recorded as failed with the same message
    scene_file = tmp_path / "small_wet.toml"
    scene_file.write_text(WET_SCENE)
    monkeypatch.setenv("PATH", "/nonexistent")
    record = run_scene(load_scene(scene_file), "openfoam", tmp_path / "out", RunOptions(progress=False))
    assert record.status == "failed" and "interFoam not found" in record.reason


def _solver_pid(folder: Path, tool: bytes = b"interFoam") -> int | None:
    """The pid of the interFoam (or `tool`: mpirun) process running on `folder` (its command line names the case)."""
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if cmd and cmd[0].endswith(tool) and str(folder).encode() in cmd:
            return int(proc.name)
    return None


def _killed_after_20_steps(folder: Path, ranks: int, tool: bytes, sig: int):
    """Run a 3 s case in `folder` on `ranks`, send `sig` to its `tool` process (interFoam or mpirun) once the log
    holds 20 steps, and return the run's result."""
    box = {}
    worker = threading.Thread(target=lambda: box.setdefault("r", run_case(small_case(end_time=3.0), folder,
                                                                          ranks=ranks, progress=False)))
    worker.start()
    deadline, killed = time.monotonic() + 60, False
    while time.monotonic() < deadline and worker.is_alive():
        log = folder / "log.interFoam"
        pid = _solver_pid(folder, tool)
        if pid and log.exists() and log.read_text(errors="replace").count("\nTime = ") >= 20:
            os.kill(pid, sig)
            killed = True
            break
        time.sleep(0.05)
    worker.join(timeout=60)
    assert killed and not worker.is_alive()
    return box["r"]


@foam
def test_a_killed_solver_ends_the_run_as_failed(tmp_path):
    result = _killed_after_20_steps(tmp_path / "case", 1, b"interFoam", signal.SIGKILL)
    assert result.status == "failed"
    assert "interFoam was killed by SIGKILL at t = " in result.reason
    assert 0 < result.sim_time < 3.0


@foam
def test_a_signal_to_mpirun_is_recorded_as_a_kill_that_a_campaign_resumes(tmp_path):
    """mpirun passes a SIGTERM sent to it on to the ranks and exits with status 1, writing nothing: recorded as a
    kill (store.MACHINE_STOPS, so a campaign resumes it), not as the solver's own failure."""
    from comparisons.store import MACHINE_STOPS
    result = _killed_after_20_steps(tmp_path / "case", 2, b"mpirun", signal.SIGTERM)
    assert result.status == "failed" and "interFoam was killed by a signal to mpirun at t = " in result.reason
    assert any(mark in result.reason for mark in MACHINE_STOPS) and 0 < result.sim_time < 3.0
    assert _solver_pid(tmp_path / "case") is None  # its ranks went with it
    # a rank that fails on its own, under the real mpirun, stays the tool's own failure (mpirun says so)
    from openfoam_cases.runner import _execute, _Failure, find_tool, foam_environment
    env = foam_environment()
    mpirun = [find_tool("mpirun", env), "-np", "2", "--oversubscribe"] + ["--allow-run-as-root"] * (os.geteuid() == 0)
    with pytest.raises(_Failure, match="^false exited with status 1; see "):
        _execute(mpirun + ["false"], tmp_path, tmp_path / "log.false", env, stall_s=30, deadline=time.monotonic() + 30)


def _killed_in_second_segment(case, folder: Path, ranks: int) -> None:
    """Run `case` in `folder` on `ranks` and SIGKILL its solver after a complete write of its second segment."""
    box = {}
    worker = threading.Thread(target=lambda: box.setdefault("r", run_case(case, folder, ranks=ranks, progress=False)))
    worker.start()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and worker.is_alive():
        latest = last_complete_time(case, folder, ranks)
        # any complete write of the second segment before the last: on a loaded machine the poll can miss a
        # narrower window (seen: the run ended uninterrupted while another campaign shared the cores)
        if latest and 0.2 < float(latest) < case.end_time and (pid := _solver_pid(folder)):
            os.kill(pid, signal.SIGKILL)
            break
        time.sleep(0.02)
    worker.join(timeout=60)
    assert box["r"].status == "failed" and "killed" in box["r"].reason


@foam
@pytest.mark.parametrize("stopped, resumed_on", [(1, 2), (2, 1)])
def test_a_stopped_run_resumes_on_other_ranks_to_the_serial_fronts(dry_runs, tmp_path, stopped, resumed_on):
    """Killed on one rank and resumed on two, or the other way: the kept writes are brought back into the case
    folder and the restart write decomposed anew, and the run ends with the uninterrupted serial run's write times
    and fronts within a tenth of a cell (two ranks alone give 5e-6 m), every write in the case folder and no
    rank's folder left. A decomposed stopped run's `reconstructed_copy` is the same run on one rank: the writes
    its ranks held up to the restart, in its case folder, resumable."""
    case, (serial, res1), _ = dry_runs
    folder = tmp_path / "case"
    _killed_in_second_segment(case, folder, stopped)
    restart = restart_time(case, folder)[0]  # the latest complete write that progress.json has the cost of
    if stopped > 1:
        copy = tmp_path / "copy"
        assert reconstructed_copy(case, folder, copy) == restart
        held = sorted((d.name for d in (folder / "processor0").glob("0.*") if float(d.name) <= float(restart)),
                      key=float)
        assert sorted((d.name for d in copy.glob("0.*")), key=float) == held
        assert resume_ranks(copy) == 1 and not list(copy.glob("processor*")) and resume_problem(case, copy) == ""
    resumed = run_case(case, folder, ranks=resumed_on, progress=False, resume=True)
    assert resumed.status == "ok", resumed.reason
    assert resumed.ranks == resumed_on and resumed.resumed_at == [float(restart)]
    res = CaseFields(folder)
    np.testing.assert_allclose(res.times, res1.times, rtol=1e-12)
    assert np.abs(fronts(res, 0.0) - fronts(res1, 0.0)).max() <= 0.1 * CELL
    assert not list(folder.glob("processor*")) and resume_ranks(folder) == resumed_on


@foam
@pytest.mark.parametrize("ranks", [1, 2])
def test_a_stopped_run_resumes_from_its_last_complete_write_to_the_uninterrupted_fields(dry_runs, tmp_path, ranks):
    """Killed in its second segment, a run continues from its last complete written time (a field cut short there,
    a restart field or MULES's alphaPhi0.water, sends it one write further back) to the uninterrupted run's written fields, to the 10 digits a restart reads,
    in as many steps; its seconds add the killed call's up to that write. Another case's folder is refused."""
    case, (serial, res1), (parallel, res2) = dry_runs
    reference, fields = (serial, res1) if ranks == 1 else (parallel, res2)
    folder = tmp_path / "case"
    _killed_in_second_segment(case, folder, ranks)
    written = sorted((d.name for d in (folder if ranks == 1 else folder / "processor0").glob("0.*")), key=float)
    written = written[: written.index(last_complete_time(case, folder, ranks)) + 1]
    assert resume_problem(replace(case, h0=0.9), folder) == "the case in the folder was written for other parameters"
    if ranks == 1:  # the last write cut short, in a restart field or in any other: the run goes back one more
        for name in ("U.gz", "alphaPhi0.water.gz"):
            last = folder / written[-1] / name
            assert last.is_file()
            whole = last.read_bytes()
            last.write_bytes(whole[:-20])
            assert last_complete_time(case, folder, ranks) == written[-2]
            last.write_bytes(whole)
        last.write_bytes(whole[:-20])
        written = written[:-1]
    # interFoam widens timePrecision when 10 digits cannot tell its writes apart (seen at 1/13 s intervals), so a
    # run can stop at a write named with 15 digits (the paper's 0.1 m deep wet bed: 2.46153846153846). interFoam's
    # own search for a restart folder's digits goes down from 18 and gives up when two renderings agree, which they
    # do at 18 and 17 for such names: the case must name the digits itself. A 15-digit name of that kind near the
    # restart write:
    near = (f"{float(written[-1]) + k * 1e-15:.15g}" for k in range(1, 1000))
    wide = next(name for name in near
                if restart_precision(name) == 15 and f"{float(name):.18g}" == f"{float(name):.17g}")
    for root in [folder] if ranks == 1 else [folder / f"processor{k}" for k in range(ranks)]:
        (root / written[-1]).rename(root / wide)
    progress = json.loads((folder / "progress.json").read_text())
    progress["writes"][wide] = progress["writes"].pop(written[-1])
    (folder / "progress.json").write_text(json.dumps(progress))
    written[-1] = wide
    assert resume_problem(case, folder) == ""
    resumed = run_case(case, folder, progress=False, resume=True)  # on the ranks it was decomposed for
    assert resumed.status == "ok", resumed.reason
    assert resumed.ranks == ranks and resumed.resumed_at == [float(written[-1])]
    assert resumed.steps == reference.steps
    assert 0 < resumed.earlier_wall_s < resumed.wall_s and 0 < resumed.earlier_cpu_s < resumed.cpu_s
    res = CaseFields(folder)
    np.testing.assert_allclose(res.times, fields.times, rtol=1e-13, atol=0)
    for t in fields.times:
        np.testing.assert_allclose(res.frame(t).alpha, fields.frame(t).alpha, rtol=0, atol=1e-7)


@foam
def test_a_killed_harness_leaves_no_solver_running(tmp_path):
    """The process that runs the case (a campaign worker, `dambreak run`) is killed with SIGKILL, which it cannot
    handle: its interFoam must end too (the runner asks Linux to signal the tool when its parent dies)."""
    folder = tmp_path / "case"
    code = (f"from openfoam_cases.case import DamBreakCase\nfrom openfoam_cases.config import FoamSettings\n"
            f"from openfoam_cases.runner import run_case\n"
            f"run_case(DamBreakCase({L}, {H}, {GATE}, {H0}, 0.0, 3.0, samples=60, "
            f"settings=FoamSettings(cell={CELL})), {str(folder)!r}, progress=False)")
    harness = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.monotonic() + 60
    pid = None
    while time.monotonic() < deadline and harness.poll() is None:
        pid = _solver_pid(folder)
        log = folder / "log.interFoam"
        if pid and log.exists() and log.read_text(errors="replace").count("\nTime = ") >= 5:
            break
        time.sleep(0.05)
    assert pid, "interFoam never started"
    harness.kill()
    harness.wait()
    gone_by = time.monotonic() + 10
    while _solver_pid(folder) and time.monotonic() < gone_by:
        time.sleep(0.05)
    assert _solver_pid(folder) is None


@foam
def test_a_diverging_run_stops_with_the_reason(tmp_path):
    # a fixed 0.05 s step on 0.05 m cells: Courant ~ 50 after the first step
    start = time.monotonic()
    result = run_case(small_case(fixed_dt=0.05), tmp_path / "case", progress=False)
    assert result.status == "failed"
    assert "Courant number" in result.reason and "diverged" in result.reason
    assert result.steps <= 3 and time.monotonic() - start < 30


@foam
def test_a_run_past_its_time_limit_is_stopped(tmp_path):
    start = time.monotonic()
    result = run_case(small_case(end_time=3.0), tmp_path / "case", progress=False, timeout_s=1.5)
    assert result.status == "failed" and "time limit" in result.reason
    assert time.monotonic() - start < 15
    assert _solver_pid(tmp_path / "case") is None  # the solver was ended, not left running


def test_multiphase_scene_fails_with_a_clear_message(tmp_path):
    scene_file = tmp_path / "small_wet.toml"
    scene_file.write_text(WET_SCENE + 'interface = "multiphase"\n')
    record = run_scene(load_scene(scene_file), "openfoam", tmp_path / "out", RunOptions(progress=False))
    assert record.status == "failed" and "multiphaseInterFoam case is not built" in record.reason
