"""The shipped parameter studies and Monte Carlo (esoservo study): data, no code. Each names
its base scenario relative to itself (../case1_ofceso.toml)."""
