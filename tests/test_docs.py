"""The docs site builds without a single warning (``-W``), so docs and docstrings stay in step with the code.

The build is offline (``SB3_PFPN_DOCS_OFFLINE=1``: no intersphinx inventories to fetch), as in CI.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_docs_build_without_warnings(tmp_path: Path) -> None:
    pytest.importorskip("sphinx", reason="the docs extra is not installed")
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(ROOT / "docs"), str(tmp_path)],
        capture_output=True,
        text=True,
        env=dict(os.environ, SB3_PFPN_DOCS_OFFLINE="1"),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "index.html").exists()
    assert "PFPNSACPolicy" in (tmp_path / "api.html").read_text(encoding="utf-8")
