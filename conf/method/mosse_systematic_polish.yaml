name: mosse_systematic_polish
polish_iterations: null   # taken out of `iterations`; null: iterations // 3
