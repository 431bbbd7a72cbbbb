"""Locate the shipped MJCF files, from a wheel or from a source checkout."""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_root() -> Path:
    """Folder that holds ``robots/`` and ``assets/``.

    In a wheel they are package data under ``irmarl/_data``; in a checkout
    (or an editable install) they sit beside the package.
    """
    for root in (_PACKAGE / "_data", _PACKAGE.parent):
        if (root / "robots").is_dir() and (root / "assets").is_dir():
            return root
    raise FileNotFoundError(f"irmarl data (robots/, assets/) not found under {_PACKAGE}")


def robot_xml(name: str = "turtlebot3_burger") -> Path:
    return data_root() / "robots" / name / f"{name}.xml"


def asset_xml(name: str) -> Path:
    return data_root() / "assets" / f"{name}.xml"


def train_config(name: str) -> Path:
    """A shipped training config by name (``ssg_irppo``) or a path to one."""
    path = Path(name)
    if path.suffix == ".toml" and path.is_file():
        return path
    for root in (_PACKAGE / "_data", _PACKAGE.parent):
        candidate = root / "train" / f"{name.removesuffix('.toml')}.toml"
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"train config {name!r} not found in train/")
