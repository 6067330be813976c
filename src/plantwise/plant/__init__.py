"""Plants: named submodels, connections by signal names, the plant-wide model (seed Sec. 2.1)."""

from plantwise.plant.assembly import Interconnection
from plantwise.plant.expressions import Term, format_terms, parse_terms
from plantwise.plant.plant import Plant, Submodel

__all__ = ["Plant", "Submodel", "Interconnection", "Term", "parse_terms", "format_terms"]

from plantwise.plant.description import matrices_path, read_plant, write_plant  # noqa: E402

__all__ += ["read_plant", "write_plant", "matrices_path"]
