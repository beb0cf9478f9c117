"""Load the Shadow hand from the installed ``gymnasium-robotics`` package.

The model files (``robot.xml``, ``shared.xml``, ``shared_asset.xml`` and the STL meshes) are read in place from
the package, so their ``LICENSE.md`` (Apache-2.0, kept beside them by the package) stays with them; nothing is
copied into this repository.
"""

from __future__ import annotations

import functools
from pathlib import Path

import mujoco

from dexteach.errors import DexteachError


@functools.cache
def hand_asset_dir() -> Path:
    """Folder of the gymnasium-robotics hand MJCF files."""
    try:
        import importlib.util

        spec = importlib.util.find_spec("gymnasium_robotics")
    except ImportError:  # pragma: no cover - depends on the install
        spec = None
    if spec is None or spec.origin is None:
        raise DexteachError("gymnasium-robotics is not installed; `pip install gymnasium-robotics`")
    root = Path(spec.origin).parent / "envs" / "assets"
    hand = root / "hand"
    if not (hand / "robot.xml").is_file():
        raise DexteachError(f"Shadow-hand model not found under {hand}")
    return hand


def hand_license() -> Path:
    """The licence file that must travel with the hand model."""
    return hand_asset_dir().parent / "LICENSE.md"


def load_hand_spec() -> mujoco.MjSpec:
    """A fresh MjSpec holding one right hand (``robot0:`` names) with its defaults, tendons, pairs, actuators.

    A new spec per call: ``attach_body`` moves the body out of its spec, so each copy needs its own.
    """
    hand = hand_asset_dir()
    meshdir = (hand.parent / "stls" / "hand").as_posix()
    texdir = (hand.parent / "textures").as_posix()
    xml = f"""<mujoco model="shadow_hand">
  <compiler angle="radian" coordinate="local" meshdir="{meshdir}" texturedir="{texdir}"/>
  <include file="{(hand / 'shared.xml').as_posix()}"/>
  <asset><include file="{(hand / 'shared_asset.xml').as_posix()}"/></asset>
  <worldbody><include file="{(hand / 'robot.xml').as_posix()}"/></worldbody>
</mujoco>"""
    return mujoco.MjSpec.from_string(xml)
