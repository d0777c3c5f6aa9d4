"""MJCF models shipped with cocarry (robots, objects, human), written from published data."""

from pathlib import Path

ASSETS_DIR = Path(__file__).resolve().parent
