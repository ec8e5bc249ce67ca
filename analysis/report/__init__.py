"""Presentation: run figures, open-loop figures and tables, and the reproduction paper."""
