"""The NEUSIS application: mission runner, CLI, benchmark harness, reports and plots."""
