"""Products as folders: where each file of a product is, by its name or its folder.

A product is a folder (`assets/products/<name>/`, or any folder given by its path) holding its
workflow drawing, its product file (pieces, warehouses, fixtures, attachments), its skills, its
human durations and, where they exist, its reference and calibrated duration tables. The cell
(`assets/cell/cell.toml`) is the same for every product. Every command takes `--product NAME|DIR`;
the options for single files (`--layout`, `--skills`, `--durations`, a workflow) override the
product's own.
"""

import argparse
from dataclasses import dataclass
from pathlib import Path

from twin.errors import YumiCellError

ASSETS = Path(__file__).resolve().parents[1] / "assets"
PRODUCTS = ASSETS / "products"
DEFAULT_PRODUCT = "shaker"
CELL_FILE = ASSETS / "cell" / "cell.toml"
# The files of a product folder, by their fixed names; the optional ones may be missing.
WORKFLOW, LAYOUT, SKILLS, HUMAN = "workflow.drawio", "product.toml", "skills.toml", "human.toml"
CALIBRATED, REFERENCE = "calibrated.toml", "reference.toml"


@dataclass(frozen=True)
class ProductFiles:
    """The files of one product folder."""

    name: str
    folder: Path

    @property
    def workflow(self) -> Path:
        return self.folder / WORKFLOW

    @property
    def layout(self) -> Path:
        return self.folder / LAYOUT

    @property
    def skills(self) -> Path:
        return self.folder / SKILLS

    @property
    def human(self) -> Path:
        return self.folder / HUMAN

    @property
    def calibrated(self) -> Path:
        """The durations `yumi-cell calibrate --out` writes for the product (may not exist yet)."""
        return self.folder / CALIBRATED

    @property
    def reference(self) -> Path | None:
        """A durations table to compare the calibrated one with (the shaker's: thesis table 5.1)."""
        path = self.folder / REFERENCE
        return path if path.is_file() else None

    def durations(self) -> Path:
        """The durations table a command plans with unless given one: the calibrated one."""
        if not self.calibrated.is_file():
            raise YumiCellError(f"product '{self.name}' ({self.folder}) has no {CALIBRATED} yet: give --durations, "
                                f"or write one with `yumi-cell calibrate --product {self.folder} --out "
                                f"{self.calibrated}`")
        return self.calibrated


def known_products() -> list[str]:
    return sorted(p.name for p in PRODUCTS.iterdir() if (p / LAYOUT).is_file()) if PRODUCTS.is_dir() else []


def product_files(name_or_folder: str | Path | None = None) -> ProductFiles:
    """A product by its name (a folder of `assets/products/`) or its folder (a path with a slash);
    the default product when None. Refused, in one line, when the folder does not exist or lacks its
    product file."""
    given = DEFAULT_PRODUCT if name_or_folder is None else str(name_or_folder)
    # A bare name is a bundled product; anything with a slash (./mine) is a folder.
    folder = PRODUCTS / given if "/" not in given and (PRODUCTS / given).is_dir() else Path(given)
    if not folder.is_dir():
        raise YumiCellError(f"--product {given}: no such product folder (the products in {PRODUCTS}: "
                            f"{', '.join(known_products()) or 'none'})")
    if not (folder / LAYOUT).is_file():
        raise YumiCellError(f"--product {given}: {folder} has no {LAYOUT} (a product folder holds {LAYOUT}, "
                            f"{WORKFLOW}, {SKILLS} and {HUMAN})")
    return ProductFiles(folder.resolve().name, folder)


def add_product_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--product", metavar="NAME|DIR", default=None,
                        help=f"the product: a folder of assets/products/ by its name, or a product folder "
                             f"(default: {DEFAULT_PRODUCT}); the options for single files override its own")


def fill_product_defaults(args: argparse.Namespace) -> None:
    """The files a command was not given, from its `--product`: the workflow, and the durations
    table (the product's calibrated one)."""
    if not hasattr(args, "product"):
        return
    files = product_files(args.product)
    if hasattr(args, "workflow") and args.workflow is None:
        args.workflow = str(files.workflow)
    if hasattr(args, "durations") and args.durations is None:
        args.durations = str(files.durations())
