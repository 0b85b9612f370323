"""The commands of ``aerobull``, as library calls: each runs a job and writes its files.

One module per command: ``statics``, ``task1``, ``task2``, ``sweep``, ``tune`` and
``reproduce``. Each ``run(out, ...)`` checks its inputs (``checks``; ``ValueError``
with one line), does the work, writes its figures and a ``summary.json`` into
``out`` and returns the summary. The CLI (``aerobull_jax.cli``) only parses and
prints.
"""
