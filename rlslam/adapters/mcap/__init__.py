"""MCAP logs of rlslam runs: recording, reading (whole, torn or damaged), repair, replay,
export.

Importing this package imports the `mcap` library; apps import it only when a flag
asks for a log, so `import rlslam` stays light. Channel names live in `channels`;
`framing` walks a file's records and resynchronises after a damaged one.
"""
