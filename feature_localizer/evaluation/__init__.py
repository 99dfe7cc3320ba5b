"""Offline evaluation against ground truth: runs, tables, trajectories and plots."""
