"""Scene description: frozen dataclasses loaded from TOML, meshes, textures, spectra, hover poses. Nothing here imports Mitsuba."""

from pathlib import Path

__all__ = ["SCENES_DIR"]

#: The preset scenes, rigs, dataset specs and spectra (``laserbench/scenes`` in an installed wheel).
SCENES_DIR = Path(__file__).resolve().parents[2] / "scenes"
