"""The commands of ``rrtpi-mj`` as Python functions, one module per command.

``run`` (RRTPI on a robot into a checkpointed run directory), ``render`` (a run's video),
``figures`` (the paper's figures) and ``experiment`` (the ``reproduce`` and ``compare``
sweeps). ``rrtpi_mj.cli`` parses the command line and calls them; the algorithm modules
never import them.
"""
