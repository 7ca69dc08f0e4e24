"""Fault-tolerance campaigns: spec files, the runner (local or Dask), envelope reports."""
