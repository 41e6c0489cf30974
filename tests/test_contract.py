"""The output contract: swe runs end to end through it, and a corrupt or foreign folder is refused."""
from pathlib import Path

import numpy as np
import pytest

from comparisons.contract import OutputError, read_run
from comparisons.extract import front_from_profile, front_speed
from comparisons.runs import run_scene
from comparisons.scene import load_scene
from swe import DamBreak

SCENES = Path(__file__).parent.parent / "scenes"


def test_swe_run_writes_the_contract(tmp_path):
    scene = load_scene(SCENES / "sec3_wet_bed_h1_1.0.toml")
    record = run_scene(scene, "swe", tmp_path)
    assert record.status == "ok"
    rec, tables = read_run(tmp_path / scene.name / "swe", expect_version=record.code_version)
    assert set(tables) == {"fronts", "profiles", "velocity"}  # SWE has no interface field: its contact is exact
    sol = DamBreak(10.0, 1.0, 100.0)
    f = tables["fronts"]
    np.testing.assert_allclose(f.x_front, 100.0 + sol.shock_speed * f.t, atol=0.1)  # the sampling dx
    # the common front definition recovers the bore from the written profile, within one sample
    p = tables["profiles"][tables["profiles"].t == 4.0]
    assert front_from_profile(p.x.values, p.eta.values, 10.0, 1.0) == pytest.approx(float(sol.front(4.0)),
                                                                                     abs=0.1)
    assert front_speed(f.t, f.x_front, scene.window) == pytest.approx(sol.shock_speed, rel=1e-3)
    # the water volume of each written profile equals the initial volume (no wall reached yet)
    for _, prof in tables["profiles"].groupby("t"):
        assert np.trapezoid(prof.eta, prof.x) == pytest.approx(10.0 * 100 + 1.0 * 100, rel=2e-4)


def test_dry_bed_front_follows_the_common_threshold(tmp_path):
    """On Ritter's profile h = (2 c0 - xi)^2 / (9 g) the front definition h = 0.02 h0 moves at
    (2 - 3 sqrt(0.02)) c0 = 1.576 c0, not at the tip speed 2 c0."""
    scene = load_scene(SCENES / "sec3_dry_bed.toml")
    run_scene(scene, "swe", tmp_path)
    _, tables = read_run(tmp_path / scene.name / "swe")
    c0 = np.sqrt(9.81 * 10.0)
    speed = front_speed(tables["fronts"].t, tables["fronts"].x_front, scene.window)
    assert speed == pytest.approx((2 - 3 * np.sqrt(0.02)) * c0, rel=1e-3)


def test_corrupt_or_foreign_output_is_refused(tmp_path):
    scene = load_scene(SCENES / "sec3_dry_bed.toml")
    record = run_scene(scene, "swe", tmp_path)
    folder = tmp_path / scene.name / "swe"
    with pytest.raises(OutputError, match="code version"):
        read_run(folder, expect_version=record.code_version + "-other")
    path = folder / "profiles.csv"
    path.write_text(path.read_text()[:-200])  # truncated
    with pytest.raises(OutputError, match="checksum"):
        read_run(folder)
    (folder / "run.json").unlink()
    with pytest.raises(OutputError, match="did not finish"):
        read_run(folder)


def test_gate_scene_recorded_not_applicable_for_swe(tmp_path):
    scene = load_scene(SCENES / "sec4_mixing_h1_0.030.toml")
    record = run_scene(scene, "swe", tmp_path)
    assert record.status == "not-applicable" and "moving_gate" in record.reason
    assert sorted(p.name for p in (tmp_path / scene.name / "swe").iterdir()) == ["run.json"]


def test_code_version_follows_the_code_a_run_executes(tmp_path, monkeypatch):
    """A new module in the swe package that no run imports changes the whole code's version but no solver's; a
    change to a module swe runs import changes swe's and not sph's; a change to the report (it reads runs, it
    does not make them) changes none."""
    import shutil

    from comparisons import contract
    for package in contract.PACKAGES:
        shutil.copytree(contract.ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(contract, "ROOT", tmp_path)
    before = {s: contract.code_version(s) for s in (None, "swe", "sph")}
    (tmp_path / "swe" / "_probe_version_test.py").write_text("# probe\n")
    assert contract.code_version() != before[None]
    assert {s: contract.code_version(s) for s in ("swe", "sph")} == {s: before[s] for s in ("swe", "sph")}
    with open(tmp_path / "swe" / "dambreak.py", "a") as f:
        f.write("# probe\n")
    assert contract.code_version("swe") != before["swe"] and contract.code_version("sph") == before["sph"]
    swe_now = contract.code_version("swe")
    with open(tmp_path / "comparisons" / "report.py", "a") as f:
        f.write("# probe\n")
    assert (contract.code_version("swe"), contract.code_version("sph")) == (swe_now, before["sph"])


def test_a_run_record_names_the_build_that_compiled_its_kernels(tmp_path):
    """The record's machine names the numeric libraries' versions and the CPU the kernels were built for: the
    host's, or NUMBA_CPU_NAME's when set (another build gives other last bits: comparisons/build.py)."""
    import os
    import subprocess
    import sys

    import llvmlite
    import numba
    import scipy
    from llvmlite import binding

    from comparisons.build import BUILD_KEYS, build_of
    record = run_scene(load_scene(SCENES / "exp_koshizuka_oka.toml"), "swe", tmp_path)
    assert build_of(record.machine) == {"numpy": np.__version__, "scipy": scipy.__version__,
                                        "numba": numba.__version__, "llvmlite": llvmlite.__version__,
                                        "cpu_target": numba.config.CPU_NAME or binding.get_host_cpu_name()}
    assert build_of({k: v for k, v in record.machine.items() if k != BUILD_KEYS[-1]}) is None
    named = subprocess.run([sys.executable, "-c", "from comparisons.build import build; print(build()['cpu_target'])"],
                           env={**os.environ, "NUMBA_CPU_NAME": "x86-64"}, capture_output=True, text=True, check=True)
    assert named.stdout.strip() == "x86-64"


def test_the_compile_clock_counts_numba_compiling_once():
    """A run's cost leaves out the compiling of its kernels (comparisons.runs.compile_clock): a kernel compiled
    under the clock counts its compiling CPU time; the same kernel called again under a second clock counts none."""
    from numba import njit

    from comparisons.runs import compile_clock

    def ramp_sum(n):
        total = 0.0
        for i in range(n):
            total += i * 0.5
        return total

    with compile_clock() as first:
        kernel = njit(ramp_sum)
        assert kernel(10) == 22.5
    with compile_clock() as second:
        assert kernel(4) == 3.0
    assert first.seconds > 0.005  # LLVM takes milliseconds for even this loop
    assert second.seconds == 0.0
