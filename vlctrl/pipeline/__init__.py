"""The run pipeline: prepare -> run -> score -> write, above the stages that step and score.

`vlctrl.pipeline.runs` composes `vlctrl.sim` (which steps and records) and
`vlctrl.results` (which scores and writes), which import neither each other
nor this package. The CLI (`vlctrl.cli`), the Python API (`vlctrl.api`), the
Gymnasium environment and the studies are its callers. This ``__init__``
imports nothing, so importing a module of the package loads only that module.
"""
