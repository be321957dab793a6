"""Figures (matplotlib, written to files). Plots take plain data and import no producers."""
