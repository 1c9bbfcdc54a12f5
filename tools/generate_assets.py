"""Regenerate every committed generated artefact under assets/ (run after changing a design,
the chain or the MJCF builder; tests/test_assets_current.py fails while they are stale)."""

from twin.model.assets import write_assets
from twin.paths import MJCF

if __name__ == "__main__":
    for path in write_assets(MJCF):
        print(f"wrote {path}")
