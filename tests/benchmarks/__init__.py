"""The benchmark scripts and the paper-table tools."""
