from pathlib import Path

import pytest

from jsph import scenefile
from jsph.scenes import shock_tube as st

SCENES = Path(__file__).resolve().parents[1] / "experiments" / "scenes"


def test_shipped_scene_files_load():
    files = sorted(SCENES.glob("*.toml"))
    assert len(files) >= 3
    for f in files:
        cfg, output = scenefile.load(f)
        cfg.validate()
        assert "out" in output


def test_book_and_default_files_are_the_builtin_configs():
    assert scenefile.load(SCENES / "liu_liu_book.toml")[0] == st.BOOK
    assert scenefile.load(SCENES / "liu_liu_default.toml")[0] == st.DEFAULT


def test_constant_h_file_is_the_sweeps_configuration():
    from jsph import bench

    name = "quintic, h 0.0075, dt 0.0025, fixed ends, native"
    cfg = scenefile.load(SCENES / "liu_liu_constant_h.toml")[0]
    assert cfg == bench.shock_tube_config(name, 1)


@pytest.mark.parametrize(
    "text, message",
    [
        ('scene = "pipe"\n', "key 'scene' must be one of"),
        ('scene = "shock-tube"\nkernl = "cubic"\n', "unknown key 'kernl'"),
        ('scene = "shock-tube"\nt_end = "soon"\n', "key 't_end' must be a number"),
        ('scene = "shock-tube"\nleft = [1, 0]\n', "key 'left' must be a list of 3 numbers"),
        ('scene = "shock-tube"\nleft = [0, 0, 1]\n', "left density must be positive"),
        ('scene = "shock-tube"\nconductivity = 1\n', "key 'conductivity' must be true or false"),
        ('scene = "shock-tube"\nt_end = 0.2\nt_end = 0.3\n', "not valid TOML"),
        ('scene = "shock-tube"\n[output]\ndir = "x"\n', "table [output] takes only"),
        ('scene = "dam-break"\nbase = "book"\n', "key 'base' is for scene 'shock-tube' only"),
        ('scene = "dam-break"\nwidth = 2\n', "unknown key 'width'; the dam-break keys"),
        ('scene = "dam-break"\nn = 2\n', "need at least 4 particles across the column"),
        ('scene = "hydrostatic"\ndim = 4\n', "the tank is 2D or 3D"),
        ('scene = "hydrostatic"\ndelta = "on"\n', "key 'delta' must be a number"),
    ],
)
def test_malformed_file_names_the_problem(tmp_path, text, message):
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(scenefile.SceneFileError, match=message.replace("[", r"\[")):
        scenefile.load(f)


def test_water_scene_files_are_their_configs():
    from jsph.scenes import dam_break, tank

    cfg, output = scenefile.load(SCENES / "dam_break.toml")
    assert cfg == dam_break.DamBreak(n=20, t_end_T=3.0, alpha=0.1)
    assert output == {"out": "results/dam_break"}
    cfg, _ = scenefile.load(SCENES / "hydrostatic.toml")
    assert cfg == tank.Tank(n=20, t_end=0.5)
