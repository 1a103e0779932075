name: mosse_greedy
