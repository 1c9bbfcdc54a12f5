"""Regenerate the built-in phantoms under assets/phantoms/ (tests/test_phantoms_assets.py
fails while they are stale): artery and heart, from the parameters in twin/phantoms/builtin.py."""

import time

from twin.phantoms.builtin import BUILTINS, write_builtin
from twin.phantoms.library import PHANTOMS

if __name__ == "__main__":
    for name in BUILTINS:
        start = time.perf_counter()
        g = write_builtin(name, PHANTOMS / name)
        print(
            f"wrote {PHANTOMS / name}: {len(g.mesh.faces)} faces, {len(g.hulls)} hulls, "
            f"{time.perf_counter() - start:.1f} s"
        )
