"""Figures and reports (headless matplotlib)."""
