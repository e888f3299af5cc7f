ocean: 5
