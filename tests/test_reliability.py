"""Hostile input and failures: nothing is written outside --out, nothing finished is lost, every bad input is
refused in one line (exit 2, no traceback), a kill or SIGTERM leaves a failed record, a resumed run says so,
an edited or corrupt record or figure file is refused, and two campaigns on one --out do each run once."""
import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from comparisons import cli
from comparisons.adapters import REGISTRY
from comparisons.contract import OutputError, read_run
from comparisons.scene import is_folder_name, load_scene

SCENE = """
name = "{name}"
source = "test"
[tank]
length = 2.0
height = 0.5
gate_x = 0.5
[water]
h0 = 0.2
[output]
end_time = {end_time}
times = {times}
front_samples = {front_samples}
[sph]
dr = 0.02
{sph}
[swe]
{swe}
"""


def scene_text(name="t", end_time=0.2, times="[0.1, 0.2]", front_samples=20, sph="", swe=""):
    return SCENE.format(name=name, end_time=end_time, times=times, front_samples=front_samples, sph=sph, swe=swe)


def files_under(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file() or p.is_symlink()}


def dambreak(*argv: str) -> tuple[int, str]:
    """`dambreak argv` in this process: (exit code, stderr); an exception escaping main fails the test."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(list(argv))
        except SystemExit as exc:  # argparse
            code = exc.code
    return code, err.getvalue()


def refused_cleanly(root: Path, argv: list[str], before: set[Path]) -> str:
    """Run dambreak; assert exit 2, a message and no traceback, and no new file anywhere under `root` (the
    scene's folder and --out inside it): a refused command writes nothing."""
    code, err = dambreak(*argv)
    assert code == 2, err
    assert err.strip() and "Traceback" not in err
    assert files_under(root) == before
    return err


UNSAFE_NAMES = st.one_of(
    st.sampled_from(["../../x", "..", ".", "", "/abs/x", "a/b/c", "a\nb", "a\0b", "x" * 256, " lead", "-rf"]),
    st.text(min_size=0, max_size=300).filter(lambda s: not is_folder_name(s)))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=UNSAFE_NAMES)
def test_an_unsafe_scene_name_is_refused_and_nothing_is_written(tmp_path, name):
    root = tmp_path / "a" / "b"
    root.mkdir(parents=True, exist_ok=True)
    scene = root / "scene.toml"
    scene.write_text(scene_text(name=json.dumps(name)[1:-1]))
    before = files_under(tmp_path)
    err = refused_cleanly(tmp_path, ["run", str(scene), "--solver", "swe", "--out", str(root / "out")], before)
    assert "name" in err


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(tier=UNSAFE_NAMES)
def test_an_unsafe_tier_name_is_refused_and_nothing_is_written(tmp_path, tier):
    (tmp_path / "t.toml").write_text(scene_text())
    path = tmp_path / "camp.toml"
    path.write_text(f'scenes = ["{tmp_path / "t.toml"}"]\nsolvers = ["swe"]\n[tiers.{json.dumps(tier)}]\n')
    before = files_under(tmp_path)
    err = refused_cleanly(tmp_path, ["validate", str(path), "--jobs", "1", "--out", str(tmp_path / "out"),
                                     "--store", str(tmp_path / "store")], before)
    assert "tier" in err


SIZES = st.one_of(
    st.builds(lambda n: {"front_samples": n}, st.integers(100_001, 2**62)),
    st.builds(lambda n: {"times": "[" + ", ".join(f"{(i + 1) * 1e-4:.4f}" for i in range(n)) + "]", "end_time": 10.0},
              st.integers(1001, 3000)),
    st.builds(lambda t: {"end_time": t, "times": f"[{t}]"}, st.floats(1e5, 1e12)),
    st.builds(lambda dt: {"sph": f"dt = {dt!r}"}, st.floats(1e-12, 1e-8)),
    st.builds(lambda n: {"sph": f"tensile_n = {n}"}, st.integers(17, 2**62)),
    st.builds(lambda n: {"sph": f"settle = true\nsettle_max_time = {n!r}"}, st.floats(1e5, 1e12)),
    st.builds(lambda dx: {"swe": f"dx = {dx!r}"}, st.floats(1e-12, 1e-5)),
    st.builds(lambda n: {"sph": f"threads = {n}"}, st.integers(100_000, 2**62)),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(size=SIZES)
def test_a_size_beyond_its_bound_is_refused_before_anything_runs(tmp_path, size):
    """Every size-like key has a bound, or the up-front estimate of time and memory refuses the run: no hang,
    no memory error, no traceback."""
    scene = tmp_path / "scene.toml"
    scene.write_text(scene_text(**size))
    before = files_under(tmp_path)
    start = time.monotonic()
    refused_cleanly(tmp_path, ["run", str(scene), "--out", str(tmp_path / "out")], before)
    assert time.monotonic() - start < 30


@pytest.mark.parametrize("case", ["huge integer", "nested", "directory", "link to a directory", "link loop",
                                  "fifo", "out is a file", "gate inside one spacing", "spacing and depth",
                                  "cell beyond the depth", "negative ranks", "zero jobs", "too large a file"])
def test_bad_input_is_refused_in_one_line(tmp_path, case):
    scene = tmp_path / "scene.toml"
    scene.write_text(scene_text())
    out = tmp_path / "out"
    argv = ["run", str(scene), "--solver", "swe", "--out", str(out)]
    if case == "huge integer":
        scene.write_text(scene_text().replace("length = 2.0", "length = " + "9" * 400))
    elif case == "nested":
        scene.write_text(scene_text() + "deep = " + "[" * 100_000 + "]" * 100_000 + "\n")
    elif case == "directory":
        argv[1] = str(tmp_path)
    elif case == "link to a directory":
        (tmp_path / "d.toml").symlink_to(tmp_path)
        argv[1] = str(tmp_path / "d.toml")
    elif case == "link loop":
        (tmp_path / "loop.toml").symlink_to(tmp_path / "loop.toml")
        argv[1] = str(tmp_path / "loop.toml")
    elif case == "fifo":
        os.mkfifo(tmp_path / "fifo.toml")
        argv[1] = str(tmp_path / "fifo.toml")
    elif case == "out is a file":
        out.write_text("not a folder")
        argv[-1] = str(out)
    elif case == "gate inside one spacing":
        scene.write_text(scene_text().replace("gate_x = 0.5", "gate_x = 0.005"))
        argv[3] = "sph"
    elif case == "spacing and depth":
        scene.write_text(scene_text().replace("dr = 0.02", "dr = 0.03"))  # 0.2 m is 6.67 layers
        argv[3] = "sph"
    elif case == "cell beyond the depth":
        scene.write_text(scene_text() + "[openfoam]\ncell = 0.3\n")
        argv[3] = "openfoam"
    elif case == "negative ranks":
        argv += ["--ranks", "-3"]
    elif case == "zero jobs":
        argv = ["validate", "smoke", "--jobs", "0", "--out", str(out), "--store", str(tmp_path / "store")]
    elif case == "too large a file":
        scene.write_text(scene_text() + "# " + "x" * (2 << 20) + "\n")
    before = files_under(tmp_path)
    refused_cleanly(tmp_path, argv, before)


def test_a_byte_order_mark_is_read_as_utf8(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_bytes(b"\xef\xbb\xbf" + scene_text().encode())
    assert dambreak("run", str(scene), "--solver", "swe", "--out", str(tmp_path / "out"))[0] == 0
    record, _ = read_run(tmp_path / "out" / "t" / "swe")
    assert record.status == "ok"


def test_an_edited_or_malformed_record_is_refused(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(scene_text())
    assert dambreak("run", str(scene), "--solver", "swe", "--out", str(tmp_path / "out"))[0] == 0
    folder = tmp_path / "out" / "t" / "swe"
    good = json.loads((folder / "run.json").read_text())
    read_run(folder)
    for key, value in (("cpu_s", 0.001), ("steps", 7), ("parameters", {"dx": 1.0}), ("files", [1]),
                       ("files", {"../x.csv": "0" * 64}), ("notes", "x"), ("status", 3)):
        (folder / "run.json").write_text(json.dumps({**good, key: value}))
        with pytest.raises(OutputError):
            read_run(folder)
    (folder / "run.json").write_text("[1, 2]")
    with pytest.raises(OutputError, match="not a valid run record"):
        read_run(folder)


KO = scene_text(name="ko", end_time=0.1, times="[0.05, 0.1]").replace("length = 2.0", "length = 0.584") \
    .replace("height = 0.5", "height = 0.584").replace("gate_x = 0.5", "gate_x = 0.146") \
    .replace("h0 = 0.2", "h0 = 0.292").replace("dr = 0.02", "dr = 0.0146")


def run_sph(scene: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "comparisons.cli", "run", str(scene), "--solver", "sph", "--out", str(out), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, NUMBA_NUM_THREADS="1"))


def test_a_refused_resume_leaves_a_finished_run_as_it_was(tmp_path):
    """--resume with a missing, corrupt or foreign checkpoint is refused (exit 2) before anything is written:
    the finished run's record and tables stay, byte for byte."""
    scene = tmp_path / "ko.toml"
    scene.write_text(KO)
    out = tmp_path / "out"
    assert run_sph(scene, out).returncode == 0
    folder = out / "ko" / "sph"
    kept = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file() and p.name != "checkpoint.npz"}
    checkpoint = (folder / "checkpoint.npz").read_bytes()
    for change in ("other scene", "truncated", "missing"):
        if change == "other scene":  # the same name and tank, another viscosity
            scene.write_text(KO.replace("dr = 0.0146", "dr = 0.0146\nalpha = 0.5"))
        elif change == "truncated":
            scene.write_text(KO)
            (folder / "checkpoint.npz").write_bytes(checkpoint[:-100])
        else:
            (folder / "checkpoint.npz").unlink()
        proc = run_sph(scene, out, "--resume")
        assert proc.returncode == 2 and "cannot resume" in proc.stderr and "Traceback" not in proc.stderr, change
        assert {p: p.read_bytes() for p in kept} == kept, change
    assert read_run(folder)[0].status == "ok"


def test_sigterm_leaves_a_failed_record_and_a_resumed_run_says_so(tmp_path):
    """SIGTERM during a run: its record is failed (interrupted); resumed, the record says it ran in two
    segments and counts the wall time of both."""
    scene = tmp_path / "ko.toml"
    scene.write_text(KO.replace("end_time = 0.1", "end_time = 0.3").replace("times = [0.05, 0.1]",
                                                                              "times = [0.05, 0.3]")
                     .replace("dr = 0.0146", "dr = 0.0073\ncheckpoint_every_s = 1e-9\nvtk = false"))
    out = tmp_path / "out"
    folder = out / "ko" / "sph"
    cmd = [sys.executable, "-m", "comparisons.cli", "run", str(scene), "--solver", "sph", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, NUMBA_NUM_THREADS="1"))
    deadline = time.time() + 120
    while not (folder / "frames" / "frame_0000.npz").exists() and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err
    record = json.loads((folder / "run.json").read_text())
    assert record["status"] == "failed" and "interrupted" in record["reason"]
    first_wall = record["wall_s"]
    done = REGISTRY["sph"].done_share(load_scene(scene), folder)  # what a campaign's cost estimate leaves out
    assert 0 < done < 1
    resumed = run_sph(scene, out, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    record, _ = read_run(folder)
    assert record.status == "ok" and record.notes["segments"] == 2 and len(record.notes["resumed_at"]) == 1
    assert record.notes["resumed_at"][0] == pytest.approx(done * 0.3)
    assert record.wall_s > 0.5 * first_wall  # the earlier segment's time up to its checkpoint is counted


def test_corrupt_or_foreign_figure_data_is_refused(tmp_path):
    """The SPH particles a report draws (particles.npz, checksummed in run.json): truncated, or taken from
    another run, the folder is refused; restored, it reads again."""
    scene = tmp_path / "ko.toml"
    scene.write_text(KO)
    out = tmp_path / "out"
    assert run_sph(scene, out).returncode == 0
    folder = out / "ko" / "sph"
    data = folder / "particles.npz"
    good = data.read_bytes()
    data.write_bytes(good[: len(good) // 2])
    with pytest.raises(OutputError, match="particles.npz"):
        read_run(folder)
    other = tmp_path / "other.toml"
    other.write_text(KO.replace("times = [0.05, 0.1]", "times = [0.1]"))
    assert run_sph(other, tmp_path / "other").returncode == 0
    data.write_bytes((tmp_path / "other" / "ko" / "sph" / "particles.npz").read_bytes())
    with pytest.raises(OutputError, match="checksum"):
        read_run(folder)
    data.write_bytes(good)
    read_run(folder)


def test_two_campaigns_on_one_out_run_each_run_once(tmp_path):
    (tmp_path / "t.toml").write_text(KO)
    path = tmp_path / "camp.toml"
    path.write_text(f'scenes = ["{tmp_path / "t.toml"}"]\nsolvers = ["swe", "sph"]\n[tiers.a]\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "comparisons.cli", "validate", str(path), "--jobs", "1", "--out", str(out),
           "--store", str(tmp_path / "store")]
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
    second = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
    outputs = [p.communicate(timeout=600)[0] for p in (first, second)]
    assert first.returncode == second.returncode == 0
    log = (out / "camp" / "a" / "ko" / "sph" / "log.txt").read_text()
    record, _ = read_run(out / "camp" / "a" / "ko" / "sph")
    assert record.status == "ok"
    # both report the one record: the same wall time, to the hundredth of a second
    walls = [line.split()[3] for text in outputs for line in text.splitlines() if line.split()[:2] == ["ko", "sph"]]
    assert len(walls) == 2 and walls[0] == walls[1] == f"{record.wall_s:.2f}", (walls, log)
