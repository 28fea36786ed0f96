"""Reports from saved results: the paper's figures and the reproduction table."""
