name: mosse_weights_polish
polish_iterations: null   # null: the solver's iterations
