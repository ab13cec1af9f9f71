"""Inference drivers: MAP / SVI / NUTS, the planning loop, ArviZ conversion and diagnostics."""
