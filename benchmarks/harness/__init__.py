"""The harness: from a run spec and a dataset folder to run and suite folders of measured numbers.

Data flows one way through it:

- ``spec``: what to run; its fields declare the ``bench run`` flags and the suite keys.
- ``data``: ``open_dataset``, the dataset made or checked and its z-scored window sets;
  ``dataset_info`` the physical constants estimators get in place of the manifest.
- ``estimator_params``: an estimator by name and the hyperparameters a spec gives it.
- ``metrics``: error metrics, pure functions of arrays; ``online``: the online metrics (detection
  delays, σ against the time since a boundary), likewise.
- ``runner``: one run folder (``bench run``) and ``bench eval``; ``timing``: the one way a latency
  is timed (one thread, warm-up, median) and the machine's load kept beside it.
- ``online_measure``: the selected model streamed over the test walks in each of its modes (the
  run's ``online`` record); ``online_model``: a saved run used online (``load_streamer``, ``bench
  stream``) with ``sensor_health`` (its flag of a sensor group that reads dead, stuck or out of
  range); ``walk``: ``bench walk``, a new walk with the estimator in the loop, its controller
  blind or driven by a belief ``beliefs`` names (the truth, or the estimate); ``closed_loop``:
  many such walks on a ground, one row a walk (falls, speed, the belief's error), and
  ``loop_metrics`` their metrics (the fall rate's Wilson interval, stalls, falls per km);
  ``loop_spec`` a suite file's ``[grounds]``, ``[loop]`` and ``[datasets]`` tables, and
  ``loop_runner`` the suite's grounds walked by every walker into ``closed_loop.parquet``;
  ``model_gait``: a dataset walked by a run's model, its estimate the belief (a DAgger round's walks).
- ``suite`` / ``suite_runner``: a suite file's cells, and a suite folder of cached cells; ``shift``
  / ``shift_runner``: the robustness suite's shifted test walks and sensors, and every finished
  cell's model tested on them; ``stretches``: every finished cell's σ over contiguous stretches of
  its joined test walks (the thesis's test condition); ``references``: what the suite's dataset
  alone sets, the oracle rules of the label-timing floor and the label spread.
- ``regress``: CI's comparison with the committed baseline, under ``numerics``' pinned kernels.

What they write is typed in ``records`` (a run's metrics, a cell, a results row) and labelled by
``versions`` (the code version, with ``plugin_source`` for a plugin; the git commit); ``summary``
prints a run for the terminal. The files of those folders are read back through ``records``,
``run_folder``, ``cell_check`` and ``suite_files``. Nothing here imports a plotting library: a
caller that wants a run's figures passes a function that draws them.
"""
