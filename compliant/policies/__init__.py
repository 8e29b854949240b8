"""Per-tick policies: a learnt model and its gain law → a command at every control tick.

Used alike by the experiments, the command line and the benchmarks (layer between control and
learning in docs/architecture.md).
"""
