"""Command-line interface (``underact``): thin commands over the library."""
