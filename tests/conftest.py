"""Shared test helpers."""

from __future__ import annotations

from pathlib import Path

from visavoid.sim.worlds.custom import custom_world as hand_world

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"

__all__ = ["SHARED_DATA", "hand_world"]
