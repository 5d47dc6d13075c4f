"""Where the data files the package ships live: the robot asset and the scenario files.

The repository keeps them in its top-level ``assets/`` and ``scenarios/`` folders. A
wheel carries them inside the package, as ``mjnav/assets`` and ``mjnav/scenarios``
(``pyproject.toml`` maps the two folders to those package names). ``data_dir`` finds
them either way: inside the installed package first, else beside it in a checkout (an
editable install or ``PYTHONPATH``).
"""

from __future__ import annotations

from pathlib import Path

#: The folders of data files, by name.
DATA_FOLDERS = ("assets", "scenarios")

_PACKAGE = Path(__file__).resolve().parents[1]  # the mjnav package


def data_dir(name: str) -> Path:
    """The folder of the shipped data files ``name`` (one of ``DATA_FOLDERS``)."""
    if name not in DATA_FOLDERS:
        raise ValueError(f"data folder {name!r}: expected one of {DATA_FOLDERS}")
    installed = _PACKAGE / name
    if installed.is_dir():
        return installed
    checkout = _PACKAGE.parent / name
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(
        f"mjnav's {name!r} folder is in neither {installed} (installed wheel) nor "
        f"{checkout} (checkout): reinstall mjnav"
    )
