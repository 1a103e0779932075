name: mosse_equal
