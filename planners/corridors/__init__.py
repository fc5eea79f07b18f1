"""The corridor QPs: one agent's (Stage 2, final re-solve, execution) and P5/P6's joint QP."""
