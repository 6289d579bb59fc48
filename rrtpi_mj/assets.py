"""Where the MJCF models shipped with the package live, for editable and wheel installs alike."""

from __future__ import annotations

from pathlib import Path

from rrtpi_mj.errors import ConfigurationError

_PACKAGE_DIR = Path(__file__).resolve().parent
# A wheel carries models/ inside the package (pyproject force-include); a source
# checkout or an editable install keeps it at the repository root.
_CANDIDATES = (_PACKAGE_DIR / "models", _PACKAGE_DIR.parent / "models")


def models_dir() -> Path:
    """The directory holding the package's MJCF files.

    Raises:
        ConfigurationError: if neither the installed nor the source location exists.
    """
    for candidate in _CANDIDATES:
        if candidate.is_dir():
            return candidate
    raise ConfigurationError(
        "rrtpi_mj cannot find its models/ directory (looked in "
        + ", ".join(str(c) for c in _CANDIDATES)
        + "); reinstall the package with `pip install .` from a full checkout"
    )


def model_path(filename: str) -> Path:
    """The path of one shipped MJCF file, e.g. ``model_path("point_mass_puddle.xml")``.

    Raises:
        ConfigurationError: if the file is not shipped.
    """
    path = models_dir() / filename
    if not path.is_file():
        shipped = sorted(p.name for p in models_dir().glob("*.xml"))
        raise ConfigurationError(f"no model {filename!r} in {models_dir()}; shipped: {shipped}")
    return path
