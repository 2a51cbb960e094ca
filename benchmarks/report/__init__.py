"""Reports: read a finished suite folder, never train. One module a concern, in the order a report is made:

- ``aggregate``: the results table -> one typed ``CellRow`` per cell; the cells' documents; the
  error-against-boundary series.
- ``ranking``: the estimators compared at a shared window (paired bootstrap over the same test windows).
- ``tables``: the cells, ranking and window tables as (header, body) of strings; ``online``: a cell's
  online figures as the tables show them; ``calibration``: how far to trust each predictive σ;
  ``robustness``: each estimator's σ under each shift over its in-distribution σ; ``augmentation``:
  each augmented network beside its plain twin, with the interval of their difference; ``closed_loop``:
  falls, speed and the belief's error of each walker on each ground, and the estimators ranked by
  the falls they prevent.
- ``thesis``: everything about the thesis: its published figures beside ours, Table 5.1 on our data,
  its conclusions checked against our numbers; ``thesis_gap``: the gap to its σ taken apart (both
  units, contiguous stretches, the label spread, the oracle floor, the 8 m cell).
- ``figures``: the run's and the suite's PNG figures (matplotlib's Figure API; no pyplot), one
  module a kind of figure: ``fig_bars`` (σ per entry), ``fig_histograms`` (test errors),
  ``fig_sweep`` (σ against window), ``fig_boundary`` (σ against the distance to, and the time since,
  a boundary), ``fig_reliability`` (coverage against nominal), ``fig_robustness`` (the shift heat
  map), ``fig_stretches`` (σ over contiguous stretches), ``fig_closed_loop`` (falls and speed on
  each ground), ``fig_validation`` (validation loss
  per epoch); ``fig_labels`` holds their words and ``fig_scales`` the ranges and ticks they share.
  ``walk_figure``: ``bench walk``'s GIF.
- ``contents``: what a report says, in order (notes, table sections, findings), as a document.
- ``render``: the report as markdown and as one self-contained HTML page.
- ``report``: ``write_report`` and ``find_suite_folder``, which put them together.
"""
