"""Sphinx configuration for the sb3-pfpn documentation (MyST markdown, furo theme).

Build: ``make docs`` (``sphinx-build -W -b html docs docs/_build/html``); ``make docs-strict`` adds
``-n`` (every cross-reference must resolve).

Cross-references into Python, NumPy, PyTorch, Stable-Baselines3 and Gymnasium resolve through
intersphinx, whose inventories are fetched over the network at build time. Where there is none
(this project's CI), ``SB3_PFPN_DOCS_OFFLINE=1`` (the Makefile's default) leaves intersphinx out
and the nitpicky build ignores references into those libraries instead.
"""

from __future__ import annotations

import os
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
    "sphinx.ext.intersphinx",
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

# ----- cross-references ------------------------------------------------------------
OFFLINE = os.environ.get("SB3_PFPN_DOCS_OFFLINE", "0") == "1"
_INVENTORIES = {
    "python": ("https://docs.python.org/3", None),
    "numpy": ("https://numpy.org/doc/stable", None),
    "torch": ("https://docs.pytorch.org/docs/stable", None),
    "stable_baselines3": ("https://stable-baselines3.readthedocs.io/en/master", None),
    "sb3_contrib": ("https://sb3-contrib.readthedocs.io/en/master", None),
    "gymnasium": ("https://gymnasium.farama.org", None),
}
intersphinx_mapping = {} if OFFLINE else _INVENTORIES
_EXTERNAL = r"(torch|numpy|stable_baselines3|sb3_contrib|gymnasium|optuna|matplotlib|rl_zoo3|pathlib|collections|typing)"
nitpick_ignore_regex = [
    # The short module aliases of type hints (``th.Tensor``, ``np.ndarray``, ``spaces.Box``), which
    # autodoc leaves unqualified, and SB3's type aliases, which have no documented target.
    (r"py:.*", r"(th|np|nn|F|spaces|gym)\..+"),
    (r"py:.*", r"(Schedule|GymEnv|PyTorchObs|MaybeCallback|ReplayBuffer|ActionNoise|VecEnv|BaseFeaturesExtractor)"),
    # Private bases that show-inheritance names.
    (r"py:class", r".*\._\w+"),
    # A TypeVar in a return annotation and an undocumented base class of the DPG baselines.
    (r"py:class", r"sb3_pfpn\.common\.distributions\.SelfPFPNDistribution"),
    # pathlib.Path as a property's return type, which autodoc leaves unqualified
    (r"py:class", r"Path"),
]
if OFFLINE:
    nitpick_ignore_regex.append((r"py:.*", _EXTERNAL + r"(\..+)?"))

# ----- HTML ----------------------------------------------------------------------
html_theme = "furo"
html_title = f"sb3-pfpn {release}"
