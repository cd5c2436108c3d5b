"""The command line run in-process, as the tests call it, and the one-line error every user mistake ends in."""

from click.testing import CliRunner

from quadfdd.cli import main


def run(*args):
    """`quadfdd ARGS...` through click's runner (arguments turned to strings: paths may be given)."""
    return CliRunner().invoke(main, [str(a) for a in args])


def one_line(out, code, *fragments):
    """`out` is the exit `code` and one line ``Error: ...`` holding every fragment."""
    assert out.exit_code == code, out.output
    assert out.output.startswith("Error: ") and out.output.count("\n") == 1, out.output
    for f in fragments:
        assert f in out.output, out.output
