"""Command line interface (placeholder, replaced below)."""


def main(argv=None):
    raise SystemExit("not yet")
