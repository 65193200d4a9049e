"""Studies over many runs: one run's figures (`metrics`), `sweeps` on any
executor, `comparison` of the estimators, the fault `campaign`, and the
`autotune` of Section 6's knobs."""
