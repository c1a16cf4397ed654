import os

# Keep numerical libraries to the CI machine's size and make runs repeatable.
os.environ.setdefault("OMP_NUM_THREADS", "2")

import pytest


@pytest.fixture
def cli(capsys):
    """Run ``harborwatch.cli.main(argv)`` and return ``(exit status, stdout, stderr)``.

    argparse's own errors raise ``SystemExit``; its code is returned as the exit status.
    Example: ``rc, out, err = cli(["scenarios"])``.
    """
    from harborwatch.cli import main

    def run(argv):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
        out = capsys.readouterr()
        return rc, out.out, out.err

    return run
