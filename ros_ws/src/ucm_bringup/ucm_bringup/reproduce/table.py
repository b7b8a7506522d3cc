"""The examples ``ucm reproduce`` runs and the rows of its report: data, one table.

Each plant brings its part (`ucm_dynamics.reproduction.Reproduction`, the ``reproduction``
of its `PlantSpec`): its examples and rows are data in its own folder. The table is their
concatenation in registry order (`ucm_dynamics.plants.names`); an example's ``group`` is its
plant's name, and the ``--only`` groups are the plants that have a reproduction.
"""

from __future__ import annotations

from dataclasses import replace

from ucm_dynamics import plants
from ucm_dynamics.reproduction import Example, Reproduction, Row


def _reproductions() -> dict[str, Reproduction]:
    """Plant name -> its `Reproduction`, in registry order (plants without one left out)."""
    found = {name: plants.get(name).reproduction for name in plants.names()}
    return {name: found[name] for name in found if found[name] is not None}


#: plant name -> its part of the report, in registry order
REPRODUCTIONS: dict[str, Reproduction] = _reproductions()
#: the ``--only`` groups: the plants with a reproduction
GROUPS: tuple[str, ...] = tuple(REPRODUCTIONS)
EXAMPLES: tuple[Example, ...] = tuple(
    replace(example, group=name)
    for name, part in REPRODUCTIONS.items()
    for example in part.examples
)
ROWS: tuple[Row, ...] = tuple(row for part in REPRODUCTIONS.values() for row in part.rows)
