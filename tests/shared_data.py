"""Where the shared KITTI samples lie when present: ../shared/kitti beside the checkout."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED_KITTI = ROOT.parent / "shared" / "kitti"
