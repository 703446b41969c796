"""docs/equations.md maps every equation of the paper to code: each name it gives must exist,
and every equation from (1) to (34) must have a row."""
import importlib
import re
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "equations.md"


def _resolve(dotted: str):
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(dotted)


def test_every_function_the_equation_index_names_exists():
    names = set(re.findall(r"`((?:linmodel|comparisons|dem_reference)(?:\.\w+)+)`", DOC.read_text()))
    assert len(names) > 25
    missing = []
    for n in sorted(names):
        try:
            assert callable(_resolve(n)) or _resolve(n) is not None
        except (ImportError, AttributeError):
            missing.append(n)
    assert not missing, f"docs/equations.md names what does not exist: {missing}"


def test_every_equation_of_the_paper_has_a_row():
    rows = re.findall(r"^\| \((\d+)\)(?:-\((\d+)\))? \|", DOC.read_text(), re.M)
    covered = set()
    for a, b in rows:
        covered |= set(range(int(a), int(b or a) + 1))
    assert covered == set(range(1, 35)), sorted(set(range(1, 35)) - covered)
