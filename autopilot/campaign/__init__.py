"""Campaigns: many `formation simulate` runs of varied missions on Dask (`formation sweep`, docs/campaigns.md).

``spec`` reads and checks a campaign file, ``overrides`` sets mission keys by dotted path,
``rows`` expands a campaign into its rows (each one `formation simulate` command), ``worker``
runs rows in a Dask worker, ``store`` streams finished rows to the results folder, ``runner``
drives the cluster, ``summary`` prints percentiles and draws the plots, ``cli`` is the command.
"""
