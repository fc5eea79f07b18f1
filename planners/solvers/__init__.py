"""Solver plumbing shared by every stage: the decision-vector layout, variable bounds, CasADi
building blocks and parameter declarations, the PIQP wrapper, the settings of every solver and
the cache of built solvers."""
