"""No function over 60 lines in ledsim/ and led_depth/ (issue 11: short, named steps), except the
file-format parsers and the table-driven map builders, named here so a new long one fails."""
import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MAX_LINES = 60
EXEMPT = {("ledsim/photometry/ies.py", "read_ies"), ("ledsim/photometry/ldt.py", "read_ldt"),   # parsers
          ("ledsim/scenes/maps.py", "_grid"), ("ledsim/scenes/maps.py", "_open_road")}          # map tables


def _long_functions():
    for package in ("ledsim", "led_depth"):
        for path in sorted((REPO / package).rglob("*.py")):
            rel = path.relative_to(REPO).as_posix()
            for node in ast.walk(ast.parse(path.read_text(), rel)):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines = node.end_lineno - node.lineno + 1
                    if lines > MAX_LINES:
                        yield rel, node.name, lines


def test_no_long_functions_beyond_the_exempt_ones():
    found = {(rel, name): lines for rel, name, lines in _long_functions()}
    assert set(found) - EXEMPT == set(), sorted(found.items())
