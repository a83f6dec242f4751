"""pfcgen.runtime: load the generated library, hold the controller state, simulate, plot, CLI."""
