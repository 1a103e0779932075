name: mosse_equal_polish
polish_iterations: null   # null: the solver's iterations
