"""Scene files: every shipped scene loads, and bad ones are refused naming the file, key and value."""
import json
import math
import tomllib
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from comparisons.effects import not_applicable_reason, scene_effects
from comparisons.scene import SceneError, load_scene

SCENES = sorted(p for p in (Path(__file__).parent.parent / "scenes").rglob("*.toml") if "campaigns" not in p.parts)

GOOD = """
name = "t"
source = "test"
[tank]
length = 4.0
height = 2.0
gate_x = 1.0
[water]
h0 = 1.0
h1 = 0.1
[output]
end_time = 1.0
times = [0.5, 1.0]
quantities = ["profile", "front", "interface"]
[sph]
dr = 0.05
"""


def write(tmp_path, text):
    path = tmp_path / "scene.toml"
    path.write_text(text)
    return path


def test_shipped_scenes_load():
    assert len(SCENES) >= 16
    names = [load_scene(p).name for p in SCENES]
    assert len(set(names)) == len(names)


def test_good_scene_and_its_effects(tmp_path):
    s = load_scene(write(tmp_path, GOOD))
    assert (s.h0, s.h1, s.gate_x, s.lift_speed) == (1.0, 0.1, 1.0, None)
    assert s.settings["sph"].dr == 0.05 and s.settings["sph"].alpha == 0.02 and s.settings["sph"].shepard_every == 40
    assert scene_effects(s) == ["wet_bed", "two_bodies", "far_wall_impact", "back_wall_reflection"]
    assert not_applicable_reason(s, "swe") is None


def test_gate_scene_is_not_applicable_to_swe():
    s = load_scene(next(p for p in SCENES if p.name.startswith("sec4_")))
    assert "moving_gate" in scene_effects(s)
    assert "instantaneous" in not_applicable_reason(s, "swe")


BAD = [
    ("[tank]\nlength = 4.0", "[tank]\nlength = -4.0", "tank.length", "must be > 0"),
    ("h1 = 0.1", "h1 = 1.5", "water.h1", "must be < water.h0"),
    ("gate_x = 1.0", "gate_x = 5.0", "tank.gate_x", "inside the tank"),
    ("h0 = 1.0", "h0 = 3.0", "water.h0", "below the tank top"),
    ("times = [0.5, 1.0]", "times = [1.0, 0.5]", "output.times", "strictly increasing"),
    ("times = [0.5, 1.0]", "times = [0.5, 2.0]", "output.times", "end_time"),
    ("h0 = 1.0", "h0 = nan", "water.h0", "finite"),
    ("h0 = 1.0", 'h0 = "deep"', "water.h0", "must be a number"),
    ("dr = 0.05", "dr = 0.05\nalpah = 0.02", "sph.alpah", "unknown key"),
    ("dr = 0.05", "dr = 1e-6", "sph.dr", "GiB"),
    ('"front", "interface"]', '"front", "vorticity"]', "output.quantities", "one of"),
    ("h1 = 0.1", "h1 = 0.0", "output.quantities", "needs tail water"),
    ('source = "test"', 'source = "test"\ncolour = "blue"', "colour", "unknown key"),
    ("dr = 0.05", "dr = 0.05\n[reference]\nwindow = [0.6, 0.2]", "reference.window", "0 <= t0 < t1"),
    ("dr = 0.05", "dr = 0.05\n[reference]\nwindow = [0.2, 1.5]", "reference.window", "end by output.end_time"),
    ("dr = 0.05", "dr = 0.05\n[reference]\npressure_window = [0.2]", "reference.pressure_window", "0 <= t0 < t1"),
    ("dr = 0.05", "dr = 0.05\n[reference]\npressure_window = [0.2, 0.6]", "reference.pressure_window",
     "needs output.probes"),
]


@pytest.mark.parametrize("old,new,key,words", BAD, ids=[b[2] + ":" + b[3] for b in BAD])
def test_bad_scene_refused_with_file_key_value(tmp_path, old, new, key, words):
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(SceneError) as err:
        load_scene(path)
    line = next(li for li in str(err.value).splitlines() if f"'{key}'" in li)
    assert str(path) in line and words in line


def test_missing_key_and_bad_toml(tmp_path):
    with pytest.raises(SceneError, match=r"'water.h0' = \(missing\): required"):
        load_scene(write(tmp_path, GOOD.replace("h0 = 1.0\n", "")))
    with pytest.raises(SceneError, match="not valid TOML"):
        load_scene(write(tmp_path, GOOD + "\n[[[ broken"))


def test_cli_reports_bad_scene_without_traceback(tmp_path):
    path = write(tmp_path, GOOD.replace("h1 = 0.1", "h1 = -1.0"))
    proc = subprocess.run([sys.executable, "-m", "comparisons.cli", "run", str(path), "--solver", "swe",
                           "--out", str(tmp_path / "runs")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "water.h1" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "runs").exists()


VALUES = st.one_of(st.none(), st.booleans(), st.integers(-10, 10), st.floats(allow_nan=True, allow_infinity=True),
                   st.text("abc xyz-_.é", max_size=5), st.lists(st.floats(-1, 5), max_size=3))
KEYS = ["tank.length", "tank.height", "tank.gate_x", "water.h0", "water.h1", "output.end_time", "output.times",
        "sph.dr", "sph.h_factor", "sph.shepard_every", "openfoam.cell", "openfoam.interface", "gate.lift_speed"]


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def _dump(data):
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for section, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{section}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


@settings(max_examples=200, deadline=None)
@given(key=st.sampled_from(KEYS), value=VALUES)
def test_any_value_either_loads_or_is_refused_cleanly(tmp_path_factory, key, value):
    """Property: a scene with one key set to anything loads with a valid value, or is refused naming it."""
    data = tomllib.loads(GOOD)
    section, name = key.split(".")
    table = data.setdefault(section, {})
    if value is None:
        table.pop(name, None)
    else:
        table[name] = value
    if section == "gate" and value is None:
        data.pop("gate")
    path = tmp_path_factory.mktemp("h") / "scene.toml"
    path.write_text(_dump(data))
    try:
        s = load_scene(path)
    except SceneError as exc:
        text = str(exc)
        assert all(line.startswith(f"{path}: key '") for line in text.splitlines())
        if value is not None:
            assert key in text or "GiB" in text  # the key itself, or a relation naming it, or memory
        return
    assert 0 < s.gate_x < s.length and 0 <= s.h1 < s.h0 < s.height
    assert all(math.isfinite(t) and 0 < t <= s.end_time for t in s.times)
    assert list(s.times) == sorted(set(s.times))


def test_documented_key_table_is_current():
    from comparisons.scene import schema_markdown
    doc = (Path(__file__).parent.parent / "docs" / "scenes.md").read_text()
    assert schema_markdown() in doc, "docs/scenes.md is stale: regenerate it from `dambreak keys`"
