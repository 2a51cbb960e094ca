"""Reports: read a finished suite folder, never train. Cell rows and rankings from its results,
the thesis's published figures beside ours, figures, and ``report.md``/``report.html``."""
