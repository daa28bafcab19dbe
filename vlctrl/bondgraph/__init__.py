"""A small bond-graph core: elements, causality (SCAP), equations, evaluation, integration.

The flow of one graph through it:

    BondGraph --assign_causality--> Causality --build_equations--> Equations
              --compile_system--> System --integrate--> states over time

`vlctrl.bondgraph_ref` builds the paper's arm (Fig. 2, Table II) and its
controller (Fig. 8) with it. Nothing here knows about arms or MuJoCo.
"""

from __future__ import annotations

from vlctrl.bondgraph.causality import Causality, assign_causality
from vlctrl.bondgraph.elements import Element, FunctionTable, Modulus, ModulusTable
from vlctrl.bondgraph.equations import Equations, build_equations
from vlctrl.bondgraph.evaluate import BondValues, System, compile_graph, compile_system
from vlctrl.bondgraph.graph import Bond, BondGraph
from vlctrl.bondgraph.ifield import derive_ifield
from vlctrl.bondgraph.integrate import (
    METHODS,
    IntegrationResult,
    JacobianCache,
    SolverSettings,
    integrate,
    integrate_rhs,
)

__all__ = [
    "METHODS",
    "Bond",
    "BondGraph",
    "BondValues",
    "Causality",
    "Element",
    "Equations",
    "FunctionTable",
    "IntegrationResult",
    "JacobianCache",
    "Modulus",
    "ModulusTable",
    "SolverSettings",
    "System",
    "assign_causality",
    "build_equations",
    "compile_graph",
    "compile_system",
    "derive_ifield",
    "integrate",
    "integrate_rhs",
]
