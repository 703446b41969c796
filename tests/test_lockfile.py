"""tools/lockfile.py: a new lock is the tested environment's versions, plus the optional extra's pins
that environment cannot install (CHOLMOD needs Debian's SuiteSparse headers)."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCK = """# header kept
pip==1.0
setuptools==2.0
Cython==3.3.2
numpy==2.0.0
scikit-sparse==0.4.16
scipy==1.0.0
"""


def lockfile(*args):
    return subprocess.run([sys.executable, str(ROOT / "tools" / "lockfile.py"), *map(str, args)],
                          capture_output=True, text=True, check=True).stdout


def test_a_new_lock_keeps_the_optional_pins_the_environment_lacks(tmp_path):
    lock, freeze = tmp_path / "lock.txt", tmp_path / "freeze.txt"
    lock.write_text(LOCK)
    freeze.write_text("numpy==2.1.0\nscipy==1.0.0\npandas==3.0.0\n")
    assert "scikit-sparse" not in lockfile("diff", lock, freeze)  # not installed there: no drift
    lockfile("write", lock, freeze)
    lines = lock.read_text().splitlines()
    assert lines == ["# header kept", "pip==1.0", "setuptools==2.0", "Cython==3.3.2", "numpy==2.1.0",
                     "pandas==3.0.0", "scikit-sparse==0.4.16", "scipy==1.0.0"]


def test_an_environment_with_the_optional_extra_moves_its_pins(tmp_path):
    lock, freeze = tmp_path / "lock.txt", tmp_path / "freeze.txt"
    lock.write_text(LOCK)
    freeze.write_text("numpy==2.0.0\nscipy==1.0.0\nscikit-sparse==0.4.17\n")
    assert "scikit-sparse: 0.4.16 -> 0.4.17" in lockfile("diff", lock, freeze)
    lockfile("write", lock, freeze)
    assert "scikit-sparse==0.4.17" in lock.read_text().splitlines()
