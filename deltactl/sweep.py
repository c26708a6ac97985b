"""Monte-Carlo robustness sweeps (placeholder until the sweep lands)."""


def add_arguments(parser):
    """Add the ``sweep`` options to ``parser``."""


def run_cli(args):
    raise ValueError("deltactl sweep is not available yet")
