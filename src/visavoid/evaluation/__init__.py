"""Evaluation: maps, plots and (later) offline metrics, trials and reports."""
