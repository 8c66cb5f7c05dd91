"""Studies on Dask: one task per design point (executor, store, evaluate, study), the can
ring (cans), grid and Latin-hypercube sweeps (sweep), optimization (optimize), tolerance Monte
Carlo (uq), the frequency sweep (fsweep, fsweep_run, fsweep_report), design-change
attribution (attribute) and their commands."""
