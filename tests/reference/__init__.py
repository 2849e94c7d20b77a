"""Closed-form numpy reference models used to cross-check the dynamics code."""
