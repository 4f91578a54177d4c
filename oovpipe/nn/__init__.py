"""The heatmap networks and their training (needs torch: ``pip install oovpipe[train]``)."""
