"""Figures and reports (HTML) of single trials, batches and design studies."""
