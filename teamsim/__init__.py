"""Heterogeneous robotic teams mapping a building over intermittent HF, UHF and optical
links (the dissertation's chapter 2). Entry points: ``teamsim.simulation.Simulation``,
``python -m teamsim.worker`` (JSON lines), and the ``teamsim`` command (``teamsim.cli``).
Depends on numpy and the standard library only (matplotlib for plots)."""
