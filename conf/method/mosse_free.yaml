name: mosse_free
