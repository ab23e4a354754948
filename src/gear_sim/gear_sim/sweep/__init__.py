"""Labelled data sets at scale: sweep specs, the Dask runner, the manifest (``gear-sim sweep``)."""
