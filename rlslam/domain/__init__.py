"""Pure domain code: maps, SLAM, rewards, planners and policies.

Imports numpy, numba, torch and msgspec only; never an adapter, simulator,
transport or file format (a test walks the imports to hold this).
"""
