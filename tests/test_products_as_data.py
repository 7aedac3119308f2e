"""No Python in cell/ knows a product: no string in its code (docstrings and comments aside) names a
piece, warehouse, fixture, site, attachment or sub-action of a bundled product; they come from the
products' files."""

import ast
import re
from pathlib import Path

from cell.product import load_product
from conftest import PRODUCTS, ROOT


def _product_names() -> set[str]:
    names: set[str] = set()
    for folder in sorted(PRODUCTS.iterdir()):
        product = load_product(folder)
        layout = product.layout
        names |= set(layout.pieces) | set(layout.warehouses) | set(layout.fixtures)
        names |= {site for kind in layout.pieces.values() for site in kind.sites}
        names |= {site for fixture in layout.fixtures.values() for site in fixture.site_names}
        names |= {t.name for t in layout.threads} | {t.name for t in layout.tethers}
        names |= set(product.skills.sub_actions)
    # Words the cell's code has for its own things (a piece's `top`, the box's `slot`, the suction
    # `cup`, the `floor`, `inside` a wall) are no product's.
    return names - {"top", "slot", "cup", "floor", "inside"}


def _code_strings(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every string constant in the code that is not a docstring."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    docstrings = {id(node.body[0].value) for node in ast.walk(tree)
                  if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                  and node.body and isinstance(node.body[0], ast.Expr)
                  and isinstance(node.body[0].value, ast.Constant) and isinstance(node.body[0].value.value, str)}
    return [(node.lineno, node.value) for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings]


def test_no_string_in_the_cells_code_names_a_products_element() -> None:
    names = _product_names()
    assert {"large_cap", "hand_press", "Place_C1", "jig", "peg", "Press_Pins"} <= names
    pattern = re.compile(r"(?<![A-Za-z0-9_])(" + "|".join(map(re.escape, sorted(names, key=len, reverse=True)))
                         + r")(?![A-Za-z0-9_])")
    found = [f"{path.relative_to(ROOT)}:{line}: {match} in {text!r}"
             for path in sorted((ROOT / "cell").glob("*.py")) for line, text in _code_strings(path)
             for match in pattern.findall(text)]
    assert found == []
