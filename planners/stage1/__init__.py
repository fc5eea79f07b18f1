"""Stage 1, the central trajectory problem over all agents: the NLP (IPOPT), the SCP solver
(PIQP), its separation rows and matrices, the initial guesses, the passing orders and the
report-independent reference starts."""
