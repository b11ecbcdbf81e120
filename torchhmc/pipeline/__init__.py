"""The tracking pipeline: what turns a sequence into estimates and judges the search.

Today it holds the search diagnostic; the tracker, its builder and its outputs
join it in the redesign (docs/architecture.md).
"""
