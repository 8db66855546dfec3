"""The campaigns: the paper's experiments and the accuracy studies, each a set of seeded
runs on Dask (campaign.py), one result file per run, reports merged from the files."""
