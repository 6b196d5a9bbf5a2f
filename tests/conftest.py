"""Shared test set-up: this folder is on sys.path, so tests import `box_room`."""
