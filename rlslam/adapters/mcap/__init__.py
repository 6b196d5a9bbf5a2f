"""MCAP logs of rlslam runs: recording, reading (whole or torn), repair, replay, export.

Importing this package imports the `mcap` library; apps import it only when a flag
asks for a log, so `import rlslam` stays light. Channel names live in `channels`.
"""
