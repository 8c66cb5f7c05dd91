"""The ``combviz`` command: the argparse parser (``build_parser``, composed of every package's
``commands.add_parser``: each command's parser and handler sit beside its code) and ``main``.

``main`` maps outcomes to exit statuses (0 done, 2 bad input, 3 a simulation that cannot go on
or an internal error, 4 a run whose figures are not valid (``combviz.verdict.INVALID``), 130
interrupted by Ctrl-C, SIGINT or SIGTERM) and installs the SIGINT handler itself, so a command
started with SIGINT ignored (a shell's ``&``) still stops on it.
The help texts are plain text (``DESCRIPTION``, ``EPILOG``); the CLI reference in docs/ is
generated from this parser.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from pathlib import Path

from combviz.console import one_line
from combviz.errors import CombvizError, InputError

EXIT_INPUT = 2
EXIT_SIM = 3
EXIT_INTERRUPTED = 130

DESCRIPTION = """\
combviz: micro-dynamics, contact and Archard wear of gas-turbine combustor assemblies.

Simulates the parts' micron-scale vibration under combustion pressure pulsations (PyBullet
plus combviz's own contact and friction laws), turns every contact's load and rubbing
velocity into wear, maps it on the parts and predicts the inspection interval.

Start with:
  combviz run sessions/ms9e_baseline.toml     the calibrated MS9E top can: runs/ms9e_baseline/
  combviz serve                               the same design live in the browser
  combviz designs                             the built-in designs"""

EPILOG = """\
Run "combviz COMMAND --help" for a command's arguments. Documentation: docs/ (mkdocs serve).

Exit status: 0 done; 2 bad input (one line naming the file, key and value; nothing written);
3 a simulation that cannot go on, or an internal error (its traceback in a log file);
4 (run) the figures are not valid: not steady, time step too coarse or installed state not
settled (outputs written; --allow-invalid: 0);
130 interrupted (Ctrl-C, SIGINT or SIGTERM: a run keeps and writes what it computed)."""









































def build_parser() -> argparse.ArgumentParser:
    """The main parser: every package's commands (its ``commands.add_parser``), in the order
    ``combviz --help`` lists them."""
    import textwrap

    from combviz import __version__
    from combviz import commands as top
    from combviz.calibration import commands as calibration
    from combviz.correlate import commands as correlate
    from combviz.design import commands as design
    from combviz.modes import commands as modes
    from combviz.record import commands as record
    from combviz.studies import commands as studies
    from combviz.timings import help_lines
    from combviz.viewer import commands as viewer

    timed = textwrap.fill(help_lines(), 95)  # combviz/timings.json, from bench-workflows
    p = argparse.ArgumentParser(prog="combviz", description=DESCRIPTION,
                                epilog=EPILOG + (f"\n\n{timed}" if timed else ""),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"combviz {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND",
                           title="commands")
    for package, names in (
            (top, ["run"]), (modes, ["modes"]), (design, ["check", "designs"]),
            (top, ["compare"]), (calibration, ["calibrate"]), (top, ["bench"]),
            (studies, studies.STUDY_COMMANDS),  # cans, sweep, optimize, uq, ... (on Dask)
            (record, ["replay", "bench-record"]), (top, ["bench-workflows"]),
            (viewer, ["serve"]),  # the interactive browser design session
            (studies, ["attribute"]),  # design-change attribution
            (correlate, ["correlate"])):  # model accelerometers against a test
        package.add_parser(sub, names)
    _describe_commands(sub)
    if timed:
        sub.choices["run"].epilog = f"{timed}\n\n{sub.choices['run'].epilog}"
    return p


def _describe_commands(sub) -> None:
    """A command's --help opens with its one-line help (as a sentence) where it has no longer
    description, and lists the exit statuses like the main help."""
    helps = {a.dest: a.help for a in sub._choices_actions}
    for name, cp in sub.choices.items():
        if not cp.description and helps.get(name):
            h = helps[name]
            cp.description = h[0].upper() + h[1:] + ("" if h.endswith(".") else ".")
        if cp.epilog is None:
            cp.epilog = EPILOG.split("\n\n", 1)[1]
            cp.formatter_class = argparse.RawDescriptionHelpFormatter


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _error_log(exc: BaseException) -> Path | None:
    """Write the traceback of an unexpected exception to a log file in the temp folder (not
    among the user's files); its path, or None if even that fails."""
    import tempfile
    import traceback

    try:
        d = Path(tempfile.gettempdir()) / "combviz-errors"
        d.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        log = d / f"combviz-error-{stamp}-{os.getpid()}.log"
        log.write_text(f"combviz {' '.join(sys.argv[1:])}\n\n"
                       + "".join(traceback.format_exception(exc)), encoding="utf-8")
        return log
    except OSError:
        return None


def main(argv: list[str] | None = None) -> int:
    """Run a command: bad input exits 2, a simulation that cannot go on 3, Ctrl-C (SIGINT) or
    SIGTERM 130, each with one line on stderr; an unexpected exception gives one line naming
    the log file that holds its traceback (exit 3), never a bare traceback.

    SIGINT is handled the same whether or not the parent ignored it: a shell starts a
    background job (``&``) with SIGINT ignored, the ignore is inherited across exec and Python
    then never raises KeyboardInterrupt, so Ctrl-C or ``kill -INT`` did nothing. ``main``
    installs Python's own handler explicitly (and SIGTERM's), and restores both on return."""
    import signal
    import threading

    parser = build_parser()
    args = parser.parse_args(argv)
    old_handlers = {}
    if threading.current_thread() is threading.main_thread():
        old_handlers = {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
                        signal.SIGTERM: signal.signal(signal.SIGTERM, _raise_interrupt)}
    try:
        return args.func(args)
    except InputError as exc:
        print(f"combviz: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except CombvizError as exc:
        print(f"combviz: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_SIM
    except KeyboardInterrupt:
        print("combviz: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of stdout went away (| head): nothing to say
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - no flush error at exit
        return 0
    except OSError as exc:  # a path, a permission, a full disk: the environment, not a bug
        what = f"{exc.filename}: " if exc.filename else ""
        print(f"combviz: error: {what}{one_line(exc.strerror or exc)} (nothing half-written "
              "is left)", file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:  # a bug: one line, the traceback in a log file
        log = _error_log(exc)
        print(f"combviz: internal error: {type(exc).__name__}: {one_line(exc)[:300]}"
              + (f" (traceback in {log})" if log else ""), file=sys.stderr)
        return EXIT_SIM
    finally:
        for sig, old in old_handlers.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)


def entry() -> None:
    """The ``combviz`` command (console script and ``python -m combviz.cli``): ``main``, then,
    when no other thread runs, the exit handlers and the process's exit without the
    interpreter's teardown (freeing every module of numba, PyBullet, rerun and matplotlib took
    about 1.2 s of a warm ``combviz run``, 2.4 s on the loaded machine). Everything is written
    and flushed by then; ``main`` itself returns normally (for callers in Python)."""
    import atexit
    import threading

    rc = main()
    if threading.active_count() > 1:  # a thread still running: the normal exit waits for it
        sys.exit(rc)
    for f in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            f.flush()
    atexit._run_exitfuncs()  # logging's, multiprocessing's, rerun's flush...
    os._exit(rc if isinstance(rc, int) else 1)


if __name__ == "__main__":
    entry()
