"""Stage 1, the scenario: what a run depends on, and how it is loaded.

- `specs`: the frozen, self-validating dataclasses (`Scenario`, `ArmParams`, ...);
- `paper`: Table III and the stated errors, as printed;
- `gains`: the named gain sets and each controller's two main gains;
- `loading`: TOML files and mappings to a `Scenario` and back (above the registries).

Nothing is imported here, so that ``import vlctrl.scenario.specs`` stays a leaf.
"""
