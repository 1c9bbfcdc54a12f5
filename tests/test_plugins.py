"""The README's plug-in example runs as written and its controller really drives the plant."""

import re

import numpy as np

from twin.paths import REPO


def test_readme_controller_example_drives_the_plant() -> None:
    readme = (REPO / "README.md").read_text()
    section = readme.split("## Plugging in your own estimator or controller")[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    loop = namespace["loop"]
    assert loop.health.as_dict()["ok"]
    assert all(np.allclose(s.command.currents, [5.0, 0.0, 0.0]) for s in loop.samples)
    # 5 A in pair 1 (x) makes a field across the hanging tube: its tip swings towards +x
    assert loop.samples[-1].truth.tip_position[0] > 1e-3
