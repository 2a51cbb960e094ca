"""Reports: read a finished suite folder, never train. One module a concern, in the order a report is made:

- ``aggregate``: the results table -> one typed ``CellRow`` per cell; the cells' documents; the
  error-against-boundary series.
- ``ranking``: the estimators compared at a shared window (paired bootstrap over the same test windows).
- ``tables``: the cells, ranking and window tables as (header, body) of strings.
- ``thesis``: everything about the thesis: its published figures beside ours, Table 5.1 on our data,
  its conclusions checked against our numbers.
- ``figures``: the run's and the suite's PNG figures (matplotlib's Figure API; no pyplot).
- ``contents``: what a report says, in order (notes, table sections, findings), as a document.
- ``render``: the report as markdown and as one self-contained HTML page.
- ``report``: ``write_report`` and ``find_suite_folder``, which put them together.
"""
