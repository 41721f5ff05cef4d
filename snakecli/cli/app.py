"""The ``snake`` command: wires the subcommands and maps errors to exit codes.

Each subcommand lives in its own module (``plan.py``, ``simulate.py``, ...) and follows
parse -> one library call -> render. Heavy libraries (numpy, scipy, mcap, canopen,
matplotlib) are imported inside the command bodies so that ``snake --help`` stays fast.
"""

from __future__ import annotations

import os
import sys
from typing import Annotated, Optional

# OpenBLAS (numpy's, scipy's) keeps its idle threads spinning for 2^28 cycles (≈ 0.1 s) after each
# threaded call: ≈ 0.2 s of CPU a `snake simulate` for a dozen large dot products. 2^18 cycles
# (≈ 0.1 ms) still bridges the calls of one LAPACK factorisation; the threads and the results are
# the same (README, "Speed"). Read when the library loads, so set before numpy is imported; a
# value in the environment wins.
os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "18")

import typer

from snakecli import __version__
from snakecli import errors

app = typer.Typer(
    name="snake",
    help="Plan, simulate, stream, measure and evaluate trials of cable-driven snake robots.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode="rich",
)

#: Exit codes, one table for the whole tool (most specific class first)
#: (a table: rows of one shape, which a duplicates scan pairs; data, not a copy).
EXIT_CODES: list[tuple[type[BaseException], int, str]] = [
    (errors.PlantError, 3, "plant"),
    (errors.ProfileError, 3, "profile"),
    (errors.PathError, 3, "path"),
    (errors.TrialFormatError, 3, "trial file"),
    (errors.TrackerFormatError, 3, "tracker file"),
    (errors.InputError, 3, "input"),
    (errors.Unreachable, 4, "unreachable"),
    (errors.LimitViolation, 4, "limit"),
    (errors.Buckling, 4, "buckling"),
    (errors.EquilibriumError, 4, "equilibrium"),
    (errors.CompensationError, 4, "compensation"),
    (errors.PlanningError, 4, "planning"),
    (errors.BusError, 5, "bus"),
    (errors.DriveFault, 5, "drive fault"),
    (errors.StreamAborted, 6, "stream aborted"),
    (errors.HardwareError, 5, "hardware"),
    (errors.SnakeError, 1, "error"),
]

_state: dict = {"debug": False, "signal": None}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"snake {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: Annotated[bool, typer.Option("--debug", help="Show Python tracebacks for errors.")] = False,
    version: Annotated[
        Optional[bool],
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = None,
) -> None:
    """Plan, simulate, stream, measure and evaluate trials of cable-driven snake robots."""
    _state["debug"] = debug


def exit_code_for(exc: BaseException) -> tuple[int, str]:
    for cls, code, label in EXIT_CODES:
        if isinstance(exc, cls):
            return code, label
    return 1, "error"


def _register() -> None:
    from snakecli.cli import emulate, plan, simulate, stream, log, measure, evaluate, plant, calibrate  # noqa: F401  (light modules)

    plan.register(app)
    simulate.register(app)
    stream.register(app)
    emulate.register(app)
    log.register(app)
    measure.register(app)
    evaluate.register(app)
    plant.register(app)
    calibrate.register(app)


_register()


#: Exit codes outside the error classes (README, "Exit codes"): success, usage, interrupted (Ctrl-C,
#: SIGINT), terminated (SIGTERM). The README's table lists these and every code of EXIT_CODES.
EXIT_OK, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 2, 130, 143
#: The commands whose work SIGTERM ends like Ctrl-C (unwinding: no ``.part`` file is left);
#: ``stream`` and ``emulate`` handle their signals themselves.
SIGTERM_COMMANDS = frozenset({"plan", "simulate", "measure", "evaluate", "calibrate", "plant"})
#: An error line is cut to this many characters (a value quoted in it is already short).
MAX_LINE = 1000


def one_line(message: str, limit: int = MAX_LINE) -> str:
    """``message`` as one line of at most ``limit`` characters (line breaks become spaces).

    >>> one_line("a\\nb  c"), one_line("x" * 20, 8)
    ('a b c', 'xxxxx…')
    """
    text = " ".join(str(message).split())
    return text if len(text) <= limit else text[: max(limit - 3, 1)] + "…"


def _say(label: str, message: str) -> None:
    sys.stderr.write(f"snake: {label}: {one_line(message)}\n")
    sys.stderr.flush()


def _command_of(args: list[str]) -> str | None:
    return next((a for a in args if not a.startswith("-")), None)


def _remove_temporaries() -> None:
    from snakecli.io.files import remove_temporaries

    remove_temporaries()


def _run(args: list[str]) -> int:
    import contextlib
    import signal
    import warnings

    from snakecli.cli.common import finite_numbers

    debug = "--debug" in args
    cmd = typer.main.get_command(app)
    finite_numbers(cmd)  # every float option refuses NaN and infinities (README, "Bad input")
    _state["signal"] = None
    stack = contextlib.ExitStack()
    with stack, warnings.catch_warnings():
        if not debug:  # a numpy RuntimeWarning is not an error line (a refused value says what is wrong)
            warnings.simplefilter("ignore", RuntimeWarning)
        import threading

        if _command_of(args) in SIGTERM_COMMANDS and threading.current_thread() is threading.main_thread():
            def on_term(signum, frame):
                _state["signal"] = signum
                raise errors.Terminated(f"terminated by signal {signum}")

            previous = signal.signal(signal.SIGTERM, on_term)
            stack.callback(signal.signal, signal.SIGTERM, previous)
        # whatever ends the command, no temporary file of it stays (a signal may cut a writer short)
        stack.callback(_remove_temporaries)
        try:
            rv = cmd.main(args=args, prog_name="snake", standalone_mode=False)
            code = rv if isinstance(rv, int) else EXIT_OK
        except errors.SnakeError as exc:
            code, label = exit_code_for(exc)
            if getattr(exc, "signal_name", None) == "SIGTERM":  # `snake stream` stopped for SIGTERM: its line, 143
                code = EXIT_TERMINATED
            if _state["debug"] or debug:
                import traceback

                traceback.print_exc()
            _say(label, str(exc))
            return code
        except KeyboardInterrupt:
            code = EXIT_INTERRUPTED
        except OSError as exc:  # a file the user named cannot be read or written
            if _state["debug"] or debug:
                import traceback

                traceback.print_exc()
            where = exc.filename if exc.filename is not None else "file"
            _say("input", f"{where}: {exc.strerror or exc}")
            return 3
        except Exception as exc:
            # click's usage errors (typer's own error classes): one line, not the usage box
            if not (hasattr(exc, "exit_code") and hasattr(exc, "format_message")):
                raise
            if type(exc).__name__ == "NoArgsIsHelpError":  # `snake` / `snake measure` alone: the help
                exc.show()
                return int(exc.exit_code)
            hint = ""
            ctx = getattr(exc, "ctx", None)
            if ctx is not None:
                hint = f" (see '{ctx.command_path} --help')"
            _say("usage", exc.format_message() + hint)
            return EXIT_USAGE if int(exc.exit_code) == 2 else int(exc.exit_code)
        if code == EXIT_INTERRUPTED or _state["signal"] is not None:
            code = EXIT_TERMINATED if _state["signal"] == signal.SIGTERM else EXIT_INTERRUPTED
            _say("interrupted", "terminated (SIGTERM)" if code == EXIT_TERMINATED else "interrupted (Ctrl-C)")
        return code


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point. Returns (and, without ``argv``, exits with) the exit code."""
    code = _run(sys.argv[1:] if argv is None else list(argv))
    if argv is None:
        sys.exit(code)
    return code


if __name__ == "__main__":  # pragma: no cover
    main()
