"""Per-tick policies: a learnt model and its gain law → a command at every control tick.

Used alike by the experiments, the command line and the benchmarks (layer between control and
learning in docs/architecture.md).

Modules
-------
transport
    The collaborative transport (report §1): TP-GMM/GMR reference, minimal-intervention
    controller, constant-impedance baseline.
stiffness
    The SEDS state-dependent stiffness (report §2): :class:`~.stiffness.StiffnessPolicy`.
nullspace
    The null-space impedance (report §3): :class:`~.nullspace.NullspacePolicy`.
"""
