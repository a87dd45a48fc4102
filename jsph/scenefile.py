"""Scene files: a small TOML file describing a run, for ``jsph run FILE``.

    scene = "shock-tube"          # which scene: any command that runs one (``CONFIGS``)
    base = "default"              # shock-tube only: "default", "book" or "adaptive", the
                                  # scheme that the keys below modify
    left = [1.0, 0.0, 1.0]        # any field of the scene's configuration (ShockTube,
    t_end = 0.2                   # PipeShockTube, tank.Tank, bubble.Bubble, ...)
    [output]                      # optional
    out = "results/sod"

A malformed file gets a ``SceneFileError`` naming the key and the problem.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

from .scenes import blast_waves as bw
from .scenes import bubble, channel, dam_break, layers, sedov, tank
from .scenes import kelvin_helmholtz as kh
from .scenes import pipe_flow as pf
from .scenes import pipe_shock_tube as pst
from .scenes import poiseuille as ps
from .scenes import shock_tube as st

__all__ = ["SceneFileError", "load"]

# every scene command -> its configuration: a file's keys are the configuration's fields
CONFIGS = {
    "shock-tube": st.ShockTube,
    "pipe-shock-tube": pst.PipeShockTube,
    "sedov": sedov.Sedov,
    "blast-waves": bw.BlastWaves,
    "hydrostatic": tank.Tank,
    "dam-break": dam_break.DamBreak,
    "layers": layers.Layers,
    "bubble": bubble.Bubble,
    "channel": channel.Channel,
    "pipe-flow": pf.PipeFlow,
    "poiseuille": ps.Poiseuille,
    "kelvin-helmholtz": kh.KelvinHelmholtz,
}
SCENES = tuple(CONFIGS)
BASES = st.PRESETS


class SceneFileError(ValueError):
    """A scene file that cannot be run as written."""


def _coerce(path: str, key: str, value, annotation: str):
    """Check a value against a ShockTube field's annotation; return it in the field's type."""
    ann = annotation.replace(" ", "")
    optional = "None" in ann
    if value == "none" and optional:
        return None
    if ann.startswith("tuple"):
        n = None if "..." in ann else ann.count("float")  # tuple[float, ...]: any length
        if not isinstance(value, list) or (n is not None and len(value) != n):
            raise SceneFileError(
                f"{path}: key '{key}' must be a list of {n or 'any count of'} numbers, "
                f"got {value!r}"
            )
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise SceneFileError(f"{path}: key '{key}' must hold numbers, got {value!r}")
        return tuple(float(v) for v in value)
    if ann.startswith("bool|str"):  # a switch: true, false or a name
        if not isinstance(value, (bool, str)):
            raise SceneFileError(
                f"{path}: key '{key}' must be true, false or a name, got {value!r}"
            )
        return value
    if ann.startswith("bool"):
        if not isinstance(value, bool):
            raise SceneFileError(f"{path}: key '{key}' must be true or false, got {value!r}")
        return value
    if ann.startswith("int"):
        if not isinstance(value, int) or isinstance(value, bool):
            raise SceneFileError(f"{path}: key '{key}' must be an integer, got {value!r}")
        return value
    if ann.startswith("float"):
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            hint = ' (or "none")' if optional else ""
            raise SceneFileError(f"{path}: key '{key}' must be a number{hint}, got {value!r}")
        return float(value)
    if ann.startswith("str"):
        if not isinstance(value, str):
            raise SceneFileError(f"{path}: key '{key}' must be a string, got {value!r}")
        return value
    raise SceneFileError(f"{path}: key '{key}' has an unsupported type {annotation}")


def load(path) -> tuple:
    """Read a scene file; return the scene's name, its configuration and the [output]
    table."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SceneFileError(f"{path}: no such scene file") from None
    except tomllib.TOMLDecodeError as err:
        raise SceneFileError(f"{path}: not valid TOML: {err}") from None
    scene = data.pop("scene", None)
    if scene not in SCENES:
        raise SceneFileError(f"{path}: key 'scene' must be one of {SCENES}, got {scene!r}")
    if scene != "shock-tube" and "base" in data:
        raise SceneFileError(f"{path}: key 'base' is for scene 'shock-tube' only")
    base = data.pop("base", "default")
    if base not in BASES:
        raise SceneFileError(f"{path}: key 'base' must be one of {tuple(BASES)}, got {base!r}")
    output = data.pop("output", {})
    if not isinstance(output, dict) or set(output) - {"out"}:
        raise SceneFileError(f"{path}: table [output] takes only the key 'out'")
    if "out" in output and not (isinstance(output["out"], str) and output["out"]):
        raise SceneFileError(
            f"{path}: key 'out' of [output] must be a folder name (a string), got {output['out']!r}"
        )
    cls = CONFIGS[scene]
    hints = {f.name: str(f.type) for f in dataclasses.fields(cls)}
    changes = {}
    for key, value in data.items():
        if key not in hints:
            raise SceneFileError(
                f"{path}: unknown key '{key}'; the {scene} keys are {sorted(hints)}"
            )
        changes[key] = _coerce(str(path), key, value, hints[key])
    if scene == "shock-tube":
        cfg = BASES[base].replace(**changes)
    else:
        try:
            cfg = cls(**changes)
        except (TypeError, ValueError) as err:
            raise SceneFileError(f"{path}: {err}") from None
    try:
        cfg.validate()
    except ValueError as err:
        raise SceneFileError(f"{path}: {err}") from None
    return scene, cfg, output
