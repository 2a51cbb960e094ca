"""What the CLI tests share: running ``bench`` in this process, and what a refusal looks like."""

from walkbench.cli import main


def bench(capsys, *argv) -> tuple[int, str, str]:
    """``bench ARGV`` (each argument as text) in this process: its exit code, stdout and stderr."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str) -> bool:
    """Whether ``err`` is how walkbench answers bad input: one line, and no traceback."""
    return "Traceback" not in err and len(err.strip().splitlines()) == 1
