"""Terrain estimators that read the walker's sensor stream: the contract, the built-ins, the registry.

- The contract: ``base`` (``BaseEstimator``: what the harness reads) with ``shape`` (what a model
  was fitted on), ``calling`` (an estimator called as walkbench calls it: fit, predict with σ,
  threads; the harness, the streamers and the conformance suite share it), ``windows``
  (the window sets ``fit`` receives) with ``dataset_info`` (the walks' physical constants, typed),
  ``params`` (hyperparameters checked before any work), ``stream`` (one estimate a sample online),
  ``uncertainty`` (a predictive σ calibrated on validation walks) with ``novelty`` (that σ widened
  when the sensors read unlike any training walk), ``conformance`` (the checks every
  estimator passes) and ``registry`` (estimators by name, plugins by entry point).
- The networks: ``_torch`` (their modules, one training loop, saving and predicting), ``protocol``
  (optimiser, schedule, clipping), ``augment`` (training batches with sensors that die, read noisy
  or drift; off by default), ``precision`` (float32 or native bfloat16), ``recurrent_stream`` (the
  recurrent nets' stateful step in numpy); ``lstm``, ``gru``, ``mlp``, ``tcn``.
- The others: ``rocket`` (MiniRocket features with the chunked ``ridge``), ``svm``, ``ekf`` (the
  system-identification filter: its model of the walk in ``ekf_model``, streamed by ``ekf_stream``)
  and ``mean`` (the mean-label baseline).

It imports nothing of the harness or the report (a contract CI checks).
"""
