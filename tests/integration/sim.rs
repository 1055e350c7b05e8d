//! Simulator: fidelity against EvoGym, physics checks, CLI.
