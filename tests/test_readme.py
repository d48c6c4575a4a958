"""The README's Python examples run as printed; the hardware one against the firmware on a
pseudo-terminal in place of the real port."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from magsticker.sim.live.firmware_device import make_device
from magsticker.sim.live.world import FixedPose, LiveWorld
from magsticker.sim.starts import start_pose
from magsticker.spec.scene import load_scene

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
HARDWARE_PORT = "/dev/ttyACM0"


def test_the_readme_has_a_python_example():
    assert BLOCKS


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index, capsys):
    code = BLOCKS[index]
    if HARDWARE_PORT in code:
        scene = load_scene("paper-disc")
        with make_device(LiveWorld(scene, FixedPose(start_pose(scene))), "firmware") as dev:
            exec(compile(code.replace(HARDWARE_PORT, dev.port), f"README python block {index}", "exec"), {})
        assert " uT " in capsys.readouterr().out
        return
    exec(compile(code, f"README python block {index}", "exec"), {})
    out = capsys.readouterr().out
    if "result.status" in code:
        assert out.startswith("ok "), out
