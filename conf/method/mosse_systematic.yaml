name: mosse_systematic
