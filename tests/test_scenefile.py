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
    ],
)
def test_malformed_file_names_the_problem(tmp_path, text, message):
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(scenefile.SceneFileError, match=message.replace("[", r"\[")):
        scenefile.load(f)
