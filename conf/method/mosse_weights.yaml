name: mosse_weights
