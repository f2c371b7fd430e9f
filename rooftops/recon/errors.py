"""The error of the photogrammetry stages (exit code 2 at the command line)."""


class ReconstructError(ValueError):
    """The images cannot be reconstructed; the message names the files and the problem."""
