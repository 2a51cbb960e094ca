"""The ``bench`` command line and the harness that runs estimators on the shared dataset."""
