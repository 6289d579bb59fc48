"""Sphinx configuration: the user guide (Markdown pages, MyST) and the API reference (autodoc).

Build (what .ci/run does; nothing is downloaded)::

    pip install ".[docs]"
    sphinx-build -W --keep-going -b html docs docs/_build/html
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the package of this checkout, installed or not
os.environ.setdefault("MUJOCO_GL", "egl")  # importing the viz modules must not need a display

project = "rrtpi_mj"
author = "rrtpi_mj contributors"
copyright = "2026, rrtpi_mj contributors"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}  # .rst: the autosummary stubs
root_doc = "index"
# docs/results/*.md are tables written by the scripts: the pages include them ({include}), so
# they are not pages of their own.
exclude_patterns = ["_build", "results", "Thumbs.db", ".DS_Store"]

myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3

autosummary_generate = True
autosummary_imported_members = False
# A package documents only what it defines; what it re-exports (__all__) is documented where it
# is defined, so every name has one target.
autodoc_default_options = {
    "members": True,
    "show-inheritance": True,
    "ignore-module-all": True,
    # scikit-learn's generated metadata-routing methods of EnvelopeRegressor (not ours)
    "exclude-members": "set_fit_request,set_predict_request,set_score_request",
}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_mock_imports = ["ompl", "ray"]  # optional extras ("bench", "ray")
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_use_ivar = True  # Attributes: as fields, so dataclass fields are not described twice

html_theme = "furo"
html_title = "rrtpi_mj"
