"""Stage 5, the recorders and results: metrics, records, output files, figures, the MCAP log.

- `metrics`: tip-error and torque metrics, from one accumulator;
- `records`: the metrics.json record;
- `outputs`: output directories and atomic writes;
- `figures`: the run figures (the paper's Figs. 10-18);
- `mcap`: the MCAP log for Foxglove; `log_reader` reads it back (`vlctrl inspect`).
"""
