"""``ucm reproduce``: the thesis's examples re-run, one report row per number.

- `table`: the examples (which scenario, which overrides, how long) and the rows (which
  number, the thesis's or the spec's value and where it is, the tolerance and why): data,
  each plant's from its own folder (`ucm_dynamics.reproduction.Reproduction`, the
  ``reproduction`` of its `PlantSpec`), concatenated in registry order.
- `probes`: the plant's probes and series of a recording, by the example's plant.
- `runner`: runs an example through the embedded runner and the analysis of ``ucm run`` /
  ``ucm analyze`` (or the Lyapunov tool of ``ucm lyapunov``), on a process pool.
- `checks`: a row's status (pass / differs / not reproducible / failed / skipped).
- `figures`: the report's PNGs (the plants' own plots, and their thesis-vs-ucm overlays).
- `report`: report.md and the self-contained report.html.
"""
