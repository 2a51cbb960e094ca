"""The harness: from a run spec and a dataset folder to run and suite folders of measured numbers.

Data flows one way through it: ``spec`` (what to run; its fields declare the CLI flags and suite
keys) -> ``data`` (``open_dataset``: the dataset and its window sets) -> an estimator's
``fit``/``predict`` -> ``metrics`` -> ``runner`` (one run folder) -> ``suite_runner`` (a suite
folder of cells) -> ``regress`` (CI's comparison with the committed baseline). What they write is
typed in ``records`` (a run's metrics, a cell, a results row) and labelled by ``versions`` (the
code version, the git commit); ``summary`` prints a run for the terminal. The files of those
folders are read back through ``records``, ``run_folder``, ``cell_check`` and ``suite_files``. Nothing here
imports a plotting library: a caller that wants a run's figures passes a function that draws them.
"""
