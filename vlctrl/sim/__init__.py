"""Stage 4, the closed loop: one scenario or a batch of them, stepped in MuJoCo.

- `loop`: the closed loop and what it records;
- `compiled`: the compiled loop (control law and ``mj_step`` in numba);
- `batch`: many scenarios' arms in one MjModel;
- `runner`: a `Scenario` to a finished run (`prepare`, `run_scenario`).
"""
