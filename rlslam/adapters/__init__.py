"""Adapters that plug the domain's ports into the world (simulators, logs, transports)."""
