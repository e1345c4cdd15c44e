"""Sphinx configuration for the sb3-pfpn documentation (MyST markdown, furo theme).

Build: ``make docs`` (``sphinx-build -W -b html docs docs/_build/html``).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the package itself, also when it is not installed

project = "sb3-pfpn"
author = "sb3-pfpn contributors"
copyright = "sb3-pfpn contributors"
release = (ROOT / "sb3_pfpn" / "version.txt").read_text(encoding="utf-8").strip()
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]

# ----- MyST ----------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# ----- autodoc -------------------------------------------------------------------
# Real imports: the docs environment has torch, stable-baselines3 and gymnasium.
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"
autodoc_default_options = {"show-inheritance": True}

# ----- HTML ----------------------------------------------------------------------
html_theme = "furo"
html_title = f"sb3-pfpn {release}"
