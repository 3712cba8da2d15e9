"""Simulated camera and simulated DPU image processing (DESIGN.md §5)."""
