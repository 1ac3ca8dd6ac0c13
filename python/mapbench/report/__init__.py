"""Reports: figures (matplotlib, Agg) and, later, the HTML page."""
