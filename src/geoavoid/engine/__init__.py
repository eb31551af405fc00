"""The step engine: one closed-loop step, compiled or on the Python path, its record and the simulation loop."""
