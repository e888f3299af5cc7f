base: &b {seed: 1}
<<: *b
