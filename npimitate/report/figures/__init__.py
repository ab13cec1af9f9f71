"""Figures of the paper and of the package's reports (matplotlib, imported lazily)."""
