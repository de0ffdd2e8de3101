"""The research studies of asf as sweep files (see studies/README.md).

A package only so that sweep files can name the study methods of :mod:`studies.methods` as
``"studies.methods:NAME"`` (run ``asf sweep`` from the repository root).
"""
