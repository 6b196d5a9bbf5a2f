"""Live monitoring of runs in Rerun; entity paths live in `paths`.

Importing this package imports `rerun`; apps import it only when `--rerun` or
`--rerun-save` is given, so `import rlslam` stays light and monitoring costs
nothing when off.
"""
