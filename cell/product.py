"""A product brought to the cell: its folder's files read, composed into the cell and held against
each other before anything is simulated (the layout, the workflow's sub-agents and the skills), so
that every mistake in the product's data is one line naming the file and the key."""

from dataclasses import dataclass
from pathlib import Path

from cell.agents import CellAgents, cell_agents, robot_agents
from cell.layout import Layout, load_layout
from cell.scene import ROBOT_XML
from cell.subactions import SkillBook, check_skills, load_skills
from twin.mdp import DEFAULT_MAX_STATES, AssemblyMDP, compile_workflow
from twin.products import CELL_FILE, ProductFiles, product_files


@dataclass(frozen=True)
class Product:
    """One product in the cell: its files, its layout, its workflow's MDP, its skills and who is who."""

    files: ProductFiles
    layout: Layout
    mdp: AssemblyMDP
    skills: SkillBook
    agents: CellAgents
    human: Path

    @property
    def reference(self) -> Path | None:
        return self.files.reference

    @property
    def inputs(self) -> list[Path]:
        """Every file the product was read from: no output may be written over one of them."""
        return [*scene_inputs(self.layout, self.mdp), self.skills.source, self.human,
                *[path for path in (self.reference,) if path is not None]]


def scene_inputs(layout: Layout, mdp: AssemblyMDP) -> list[Path]:
    """The files a product's scene is read from: the product file, the cell file, the workflow, the
    robot's MJCF and the fixtures' MJCF files."""
    return [layout.path, layout.cell_path, Path(mdp.source), ROBOT_XML,
            *[fixture.mjcf for fixture in layout.fixtures.values() if fixture.mjcf is not None]]


def load_product(name_or_folder: str | Path | None = None, *, layout: str | Path | None = None,
                 skills: str | Path | None = None, workflow: str | Path | None = None,
                 human: str | Path | None = None, cell: str | Path | None = None,
                 page: str | None = None, max_states: int = DEFAULT_MAX_STATES) -> Product:
    """A product by its name or folder (the default product when None), its files overridden by
    the ones given, read and checked: the layout, then the workflow, then the skills against both."""
    files, composed, mdp, agents = load_scene_of(name_or_folder, layout=layout, workflow=workflow, cell=cell,
                                                 page=page, max_states=max_states)
    book = load_skills(skills or files.skills, robot_agents(composed.robot_name))
    check_skills(book, composed, mdp, agents)
    return Product(files, composed, mdp, book, agents, Path(human or files.human))


def load_scene_of(name_or_folder: str | Path | None = None, *, layout: str | Path | None = None,
                  workflow: str | Path | None = None, cell: str | Path | None = None, page: str | None = None,
                  max_states: int = DEFAULT_MAX_STATES) -> tuple[ProductFiles, Layout, AssemblyMDP, CellAgents]:
    """What the scene of a product needs, read and checked: its layout in the cell, and its workflow's
    sub-agents (a hand for each human)."""
    files = product_files(name_or_folder)
    composed = load_layout(layout or files.layout, cell or CELL_FILE)
    mdp = compile_workflow(workflow or files.workflow, page, max_states)
    return files, composed, mdp, cell_agents(mdp.sub_agents, composed.robot_name, mdp.source)
