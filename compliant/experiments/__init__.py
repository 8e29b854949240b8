"""The report's experiments. Each is a function returning a
:class:`~compliant.results.ExperimentResult`.

Experiments compute; they neither draw nor write files (the front layer does: ``compliant.plots``
draws a result's figures and ``compliant.report`` writes ``metrics.json``, the PNGs and
``report.md``). Work that can run in parallel takes a ``map_fn`` argument, a callable with the
signature of the builtin ``map``, so that the front layer can pass ``compliant.parallel``'s.
"""
