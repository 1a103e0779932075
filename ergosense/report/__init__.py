"""Reports from result files: paper-layout tables, paired statistics and figures."""
