"""The simulation: the only code importing pybullet. World building (world), the numba
contact kernel (kernel), the compiled step loop (capi), stepping and sampling a run (sim) and
the steady check of its window (steady)."""
