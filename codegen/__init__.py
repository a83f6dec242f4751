"""pfcgen.codegen: symbolic model, path, frame and control law; every result a casadi.Function."""
