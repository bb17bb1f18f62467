"""Input and output: result sets and files written atomically."""
