"""The simulation harness: SITL wiring of world and stack, scenarios, metrics, the flight log,
plots and the bench. The only part of ``ftcstack`` (with the command-line apps and the papers'
runners) that imports the world (``vehicles``)."""
