"""Reports of a benchmark run: the paper's tables, figures, the HTML page (``showme report``)."""
