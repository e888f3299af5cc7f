"""The config system: the bad-config corpus, extends, --set, round trips."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import pytest
import yaml

from oceanwarp import cli, config
from oceanwarp.schema import Config, SpectrumType

from .conftest import ROOT, files_under

BAD = ROOT / "tests" / "data" / "bad_configs"
CASES = sorted(p.stem for p in BAD.glob("*.yaml") if not p.name.startswith("_"))


def test_corpus_is_large_enough():
    assert len(CASES) >= 20


@pytest.mark.parametrize("case", CASES)
def test_bad_config(case, capsys, monkeypatch, tmp_path):
    """Each bad config gives exactly its expected first error line, exit 2, no output."""
    monkeypatch.chdir(BAD)
    expected = (BAD / f"{case}.expected").read_text().strip()
    out = tmp_path / "out"
    code = cli.main(["config", f"{case}.yaml", "--set", f"output.dir={out}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err, "no error printed"
    assert err[0] == expected
    assert all("Traceback" not in line for line in err)
    assert not out.exists()


def test_validate_reports_every_error(capsys, write_config):
    p = write_config("ocean:\n  resolution: 300\n  choppiness: -1\nsun:\n  elevation: 100\n")
    assert cli.main(["validate", str(p)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert [ln.split(": ")[1] for ln in lines] == [
        "ocean.resolution", "ocean.choppiness", "sun.elevation"]
    assert lines[0] == f"{p}:2:15: ocean.resolution: must be a power of two between 16 " \
                       "and 4096, got 300"


def test_validate_many_files(capsys, write_config):
    good = write_config("seed: 3\n", "good.yaml")
    bad = write_config("seed: -3\n", "bad.yaml")
    assert cli.main(["validate", str(good), str(bad)]) == 2
    captured = capsys.readouterr()
    assert f"{good}: ok" in captured.err
    assert f"{bad}:1:7: seed: must be >= 0, got -3" in captured.err
    assert cli.main(["validate", str(good)]) == 0


def test_defaults_have_units():
    """Every leaf field documents its unit in [brackets] (or is a choice/flag/name)."""
    def walk(model, prefix=""):
        for name, f in model.model_fields.items():
            sub = getattr(f.annotation, "model_fields", None)
            if sub is not None:
                yield from walk(f.annotation, prefix + name + ".")
            else:
                yield prefix + name, f
    missing = []
    for path, f in walk(Config):
        d = f.description or ""
        ann = str(f.annotation)
        is_choice = any(w in ann for w in ("Enum", "bool", "Literal", "str", "list")) or \
            isinstance(f.default, bool | str) or f.default is None or hasattr(f.default, "value")
        if not d:
            missing.append(path)
        elif "[" not in d and not is_choice:
            missing.append(path)
    assert not missing, f"fields without a unit in their description: {missing}"


def test_extends_deep_merges_and_resolves_relative_paths(tmp_path):
    (tmp_path / "base").mkdir()
    (tmp_path / "base" / "ocean.yaml").write_text(
        "seed: 4\nocean:\n  resolution: 64\n  spectrum:\n    wind_speed: 20\n    fetch: 50\n")
    (tmp_path / "shots").mkdir()
    shot = tmp_path / "shots" / "shot.yaml"
    shot.write_text("extends: ../base/ocean.yaml\nocean:\n  spectrum:\n    wind_speed: 5\n")
    cfg = config.load(shot)
    assert cfg.seed == 4
    assert cfg.ocean.resolution == 64
    assert cfg.ocean.spectrum.wind_speed == 5.0  # overridden
    assert cfg.ocean.spectrum.fetch == 50.0  # inherited from the sibling key


def test_extends_list_applies_in_order(tmp_path):
    (tmp_path / "a.yaml").write_text("seed: 1\nsun: {elevation: 10}\n")
    (tmp_path / "b.yaml").write_text("seed: 2\n")
    (tmp_path / "c.yaml").write_text("extends: [a.yaml, b.yaml]\n")
    cfg = config.load(tmp_path / "c.yaml")
    assert (cfg.seed, cfg.sun.elevation) == (2, 10.0)


def test_error_in_parent_names_the_parent(tmp_path, capsys):
    (tmp_path / "parent.yaml").write_text("ocean:\n  resolution: 100\n")
    (tmp_path / "child.yaml").write_text("extends: parent.yaml\nseed: 1\n")
    with pytest.raises(config.ConfigError) as e:
        config.load(tmp_path / "child.yaml")
    assert str(e.value).startswith(str(tmp_path / "parent.yaml") + ":2:15: ocean.resolution")


def test_set_overrides_parse_yaml_and_validate(write_config):
    p = write_config("ocean:\n  resolution: 64\n")
    cfg = config.load(p, ["ocean.resolution=128", "camera.position=[1, 2, 3]",
                          "ocean.spectrum.type=tma", "ocean.depth=.inf"])
    assert cfg.ocean.resolution == 128
    assert cfg.camera.position == (1.0, 2.0, 3.0)
    assert cfg.ocean.spectrum.type is SpectrumType.tma
    assert math.isinf(cfg.ocean.depth)
    with pytest.raises(config.ConfigError) as e:
        config.load(p, ["ocean.resolution=300"])
    assert str(e.value) == ("<--set ocean.resolution=300>:1:18: ocean.resolution: must be a "
                            "power of two between 16 and 4096, got 300")
    with pytest.raises(config.ConfigError) as e:
        config.load(p, ["ocean.spectrum.tpye=tma"])
    assert "did you mean ocean.spectrum.type?" in str(e.value)
    with pytest.raises(config.ConfigError) as e:
        config.load(p, ["novalue"])
    assert "expected --set key.path=value" in str(e.value)


def test_a_check_across_fields_points_at_the_field_that_was_set(write_config):
    """An error about a whole mapping (a model-level check) names the line of the field
    its message names, the --set that changed it first: not the mapping's own key."""
    p = write_config("camera:\n  position: [0, 5, 0]\n  look_at: [0, 2, -50]\n"
                     "  keys:\n    - {time: 2.0, fov: 40.0}\n    - {time: 1.0, fov: 45.0}\n")
    with pytest.raises(config.ConfigError) as e:
        config.load(p, ["camera.keys=[]", "camera.look_at=[0, 5, 0]"])
    assert str(e.value) == ("<--set camera.look_at=[0, 5, 0]>:1:16: camera: look_at must "
                            "differ from position")
    with pytest.raises(config.ConfigError) as e:
        config.load(p, ["camera.keys=[]", "camera.position=[0, 2, -50]"])
    assert str(e.value).startswith("<--set camera.position=[0, 2, -50]>:1:17: camera: ")
    with pytest.raises(config.ConfigError) as e:
        config.load(p)
    assert str(e.value) == f"{p}:5:5: camera: keys must be in increasing time order"


def test_config_command_round_trips(tmp_path, capsys):
    src = ROOT / "configs" / "default.yaml"
    assert cli.main(["config", str(src), "--set", "sun.elevation=12.5"]) == 0
    text = capsys.readouterr().out
    dumped = tmp_path / "resolved.yaml"
    dumped.write_text(text)
    again = config.load(dumped)
    assert again == config.load(src, ["sun.elevation=12.5"])
    assert again.sun.elevation == 12.5
    # defaults are filled in: every schema section appears
    assert set(yaml.safe_load(text)) == set(Config.model_fields)


def test_config_hash_ignores_output_but_not_physics():
    a = config.from_dict({})
    b = config.from_dict({"output": {"dir": "elsewhere"}})
    c = config.from_dict({"ocean": {"choppiness": 1.01}})
    assert config.config_hash(a) == config.config_hash(b)
    assert config.config_hash(a) != config.config_hash(c)


def test_alias_bomb_is_rejected_fast(tmp_path):
    levels = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 12):
        levels.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    p = tmp_path / "bomb.yaml"
    p.write_text("\n".join(levels) + "\n")
    t = time.perf_counter()
    with pytest.raises(config.ConfigError) as e:
        config.load(p)
    assert time.perf_counter() - t < 2.0
    assert "aliases are not allowed" in str(e.value)


def test_deeply_nested_document_is_rejected(tmp_path):
    p = tmp_path / "deep.yaml"
    p.write_text("a: " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(config.ConfigError) as e:
        config.load(p)
    assert "nest" in str(e.value)


def test_directory_as_config(tmp_path, capsys):
    assert cli.main(["validate", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_missing_config_file(tmp_path, capsys):
    assert cli.main(["config", str(tmp_path / "nope.yaml")]) == 2
    assert "file not found" in capsys.readouterr().err


def test_shipped_configs_validate():
    paths = sorted((ROOT / "configs").rglob("*.yaml"))
    assert paths
    for p in paths:
        config.load(p)


def test_no_temp_files_left_by_config_errors(tmp_path):
    before = files_under(tmp_path)
    (tmp_path / "x.yaml").write_text("seed: [\n")
    with pytest.raises(config.ConfigError):
        config.load(tmp_path / "x.yaml")
    assert files_under(tmp_path) == sorted([*before, tmp_path / "x.yaml"])
    assert os.listdir(tmp_path) == ["x.yaml"]


def test_paths_in_messages_are_as_given(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    Path("c.yaml").write_text("seed: x\n")
    with pytest.raises(config.ConfigError) as e:
        config.load("c.yaml")
    assert str(e.value).startswith("c.yaml:1:7: seed:")


def test_readme_reference_matches_schema():
    from oceanwarp import schema_doc

    text = (ROOT / "README.md").read_text()
    a = text.index(schema_doc.BEGIN) + len(schema_doc.BEGIN)
    b = text.index(schema_doc.END)
    assert text[a:b].strip() == schema_doc.reference().strip(), \
        "README config reference is stale: run python -m oceanwarp.schema_doc README.md"


# Strict types (issue 16): a bool is not an integer, a string is not a number or a bool,
# a float is not an integer; each of these passed validation before (width: true gave a
# 1-pixel-wide image).
@pytest.mark.parametrize(("override", "expected"), [
    ("render.width=true", "render.width: must be an integer, got true"),
    ('render.height="90"', "render.height: must be an integer, got '90' (a string: "
                           "write it without quotes)"),
    ('ocean.capillary="yes"', "ocean.capillary: must be true or false, got 'yes' (a "
                              "string: write it without quotes)"),
    ("ocean.resolution=64.0", "ocean.resolution: must be an integer, got 64.0 (write 64)"),
    ("render.png_bits=8.0", "render.png_bits: must be an integer, got 8.0 (write 8)"),
    ("camera.fov=true", "camera.fov: must be a number, got true"),
    ('camera.keys=[{time: "1"}]', "camera.keys[0].time: must be a number, got '1' (a "
                                  "string: write it without quotes)"),
    ("seed=false", "seed: must be an integer, got false"),
])
def test_strict_types_reject_lax_values(write_config, override, expected):
    p = write_config("seed: 2\n")
    with pytest.raises(config.ConfigError) as e:
        config.load(p, [override])
    assert len(e.value.issues) == 1
    assert str(e.value).endswith(expected)


def test_render_with_a_bool_width_is_refused_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    code = cli.main(["render", str(ROOT / "configs" / "default.yaml"), "-o", str(out), "-q",
                     "--set", "render.width=true", "--set", "render.height=2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err == ["<--set render.width=true>:1:14: render.width: must be an integer, got true"]
    assert not out.exists()


def test_floats_still_take_integers_and_types_are_kept(write_config):
    cfg = config.load(write_config(
        "ocean:\n  patch_size: 400\n  depth: .inf\n  capillary: true\n"
        "camera: {position: [1, 6, 0], fov: 40}\nrender: {width: 64, height: 36}\n"))
    assert cfg.ocean.patch_size == 400.0 and type(cfg.ocean.patch_size) is float
    assert cfg.camera.position == (1.0, 6.0, 0.0)
    assert all(type(x) is float for x in cfg.camera.position)
    assert type(cfg.camera.fov) is float
    assert cfg.ocean.capillary is True
    assert (cfg.render.width, cfg.render.height) == (64, 36)
    # the resolved config (floats as floats) validates back to itself
    assert config.from_dict(config.to_dict(cfg)) == cfg
