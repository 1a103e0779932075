name: mosse_free_polish
polish_iterations: null   # null: the solver's iterations
