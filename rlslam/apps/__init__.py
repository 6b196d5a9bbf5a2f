"""Command-line applications that wire adapters to the domain."""
