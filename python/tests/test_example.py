"""The example script reproduces the seed's two-IBR study (docs/python.md quotes its output)."""

import subprocess
import sys


def test_two_ibr_study(root, tmp_path):
    fig = tmp_path / "study.png"
    r = subprocess.run(
        [sys.executable, str(root / "python/examples/two_ibr_study.py"), str(fig)],
        capture_output=True, text=True, cwd=root, timeout=300,
    )
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "IBR1: gamma = 4.427688 ohm at 3693.9 rad/s (8 states)"
    assert lines[1] == "IBR2: gamma = 2.931010 ohm at 796.8 rad/s (8 states)"
    assert lines[2].startswith("IBR1: seed SEI feasible = True, sigma = 0.300026 S;")
    assert lines[3].startswith("IBR2: seed SEI feasible = True, sigma = 0.230031 S;")
    assert lines[4] == "network passivity index = 0.096667 S"
    assert lines[5] == "without SEI: stable = False, max Re(lambda) = +0.8173 1/s"
    assert lines[6] == "with SEIs: stable = True, max Re(lambda) = -1.9329 1/s"
    assert fig.stat().st_size > 20_000 and fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
