name: mosse_greedy_polish
polish_iterations: null   # taken out of `iterations`; null: iterations // 3
