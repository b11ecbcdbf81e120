"""The study: metrics against ground truth, the results store, rankings and the report."""
