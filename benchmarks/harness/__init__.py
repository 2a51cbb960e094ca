"""The harness: from a run spec and a dataset folder to run and suite folders of measured numbers.

Data flows one way through it: ``spec`` (what to run) -> ``data`` (window sets from a dataset) ->
an estimator's ``fit``/``predict`` -> ``metrics`` -> ``runner`` (one run folder) -> ``suite_runner``
(a suite folder of cells) -> ``regress`` (CI's comparison with the committed baseline). The files of
those folders are read back through ``run_folder``, ``cell_check`` and ``suite_files``. Nothing here
imports a plotting library: a caller that wants a run's figures passes a function that draws them.
"""
