"""The paper's experiments (Section III-A) on simulated captures, with the footprint added.

- `sparsity` (Table I): spins x frames per spin;
- `pose_noise` (Table II): initial pose error, default (se3) vs plane optimiser.
Each writes `table.md`, `results.json` and `plot.png` into its output folder.
"""
