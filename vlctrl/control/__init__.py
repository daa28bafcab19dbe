"""Stage 3, the controllers: the `Controller` interface, the tip PI, the registry, the baselines.

- `base`: `Controller` (reset, then torques each step) and `ControllerContext`;
- `pi`: the PI of Fig. 8;
- `kernels`: numba twins of the compiled laws, for the compiled loops;
- `registry`: every controller ``--controller`` accepts, by name;
- `baselines`: the standard controllers the paper's is compared with.

The paper's own controller is `vlctrl.controller`.
"""
