from pathlib import Path

import pytest

from jsph import scenefile
from jsph.scenes import shock_tube as st

SCENES = Path(__file__).resolve().parents[1] / "experiments" / "scenes"


def test_shipped_scene_files_load():
    files = sorted(SCENES.glob("*.toml"))
    assert len(files) >= 3
    for f in files:
        scene, cfg, output = scenefile.load(f)
        assert isinstance(cfg, scenefile.CONFIGS[scene])
        cfg.validate()
        assert "out" in output


def test_book_and_default_files_are_the_builtin_configs():
    assert scenefile.load(SCENES / "liu_liu_book.toml")[1] == st.BOOK
    assert scenefile.load(SCENES / "liu_liu_default.toml")[1] == st.DEFAULT


def test_constant_h_file_is_the_sweeps_configuration():
    from jsph import bench

    name = "quintic, h 0.0075, dt 0.0025, fixed ends, native"
    cfg = scenefile.load(SCENES / "liu_liu_constant_h.toml")[1]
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
        ('scene = "pipe-shock-tube"\nboundary = "glue"\n', "boundary must be one of"),
        ('scene = "bubble"\ncase = 3\n', "case must be 1 or 2"),
        ('scene = "layers"\nsearch = "cells"\n', "search must be one of grid, jax-md"),
        ('scene = "sedov"\ndim = 1\n', "2D or 3D"),
    ],
)
def test_malformed_file_names_the_problem(tmp_path, text, message):
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(scenefile.SceneFileError, match=message.replace("[", r"\[")):
        scenefile.load(f)


def test_water_scene_files_are_their_configs():
    from jsph.scenes import dam_break, tank

    _, cfg, output = scenefile.load(SCENES / "dam_break.toml")
    assert cfg == dam_break.DamBreak(n=20, t_end_T=3.0, alpha=0.1)
    assert output == {"out": "results/dam_break"}
    _, cfg, _ = scenefile.load(SCENES / "hydrostatic.toml")
    assert cfg == tank.Tank(n=20, t_end=0.5)


def test_every_scene_command_takes_a_scene_file(tmp_path):
    """Each scene's file is its configuration, defaults for what the file leaves out."""
    from jsph.scenes import blast_waves as bw
    from jsph.scenes import bubble, channel, layers, sedov
    from jsph.scenes import kelvin_helmholtz as kh
    from jsph.scenes import pipe_flow as pf
    from jsph.scenes import pipe_shock_tube as pst
    from jsph.scenes import poiseuille as ps

    cases = {
        "pipe-shock-tube": ('boundary = "dynamic"\nscale = 0.1\n',
                            pst.PipeShockTube(boundary="dynamic", scale=0.1)),
        "sedov": ("dim = 3\nn = 16\n", sedov.Sedov(dim=3, n=16)),
        "blast-waves": ("n = 200\n", bw.BlastWaves(n=200)),
        "layers": ("rho_gas = 1.0\npenalty = 5.0\n", layers.Layers(rho_gas=1.0, penalty=5.0)),
        "bubble": ('case = 2\nsearch = "jax-md"\n', bubble.Bubble(case=2, search="jax-md")),
        "channel": ("drive = 40.0\n", channel.Channel(drive=40.0)),
        "kelvin-helmholtz": ("mode = 2\ng = 1.5\n", kh.KelvinHelmholtz(mode=2, g=1.5)),
        "pipe-flow": ("holdup = 0.3\nn = 8\n", pf.PipeFlow(holdup=0.3, n=8)),
        "poiseuille": ('inlet = "parabolic"\n', ps.Poiseuille(inlet="parabolic")),
    }  # fmt: skip
    assert set(cases) | {"shock-tube", "hydrostatic", "dam-break"} == set(scenefile.CONFIGS)
    for name, (text, want) in cases.items():
        f = tmp_path / f"{name}.toml"
        f.write_text(f'scene = "{name}"\n{text}')
        scene, cfg, _ = scenefile.load(f)
        assert scene == name and cfg == want, name
