"""Turn the library's own errors into one clear line instead of a traceback, with exit codes scripts can trust.

Exit codes of every `dexgys` command:

* 0 (`EXIT_OK`): the work is done and every input was valid;
* 2 (`EXIT_INPUT`): a usage or input error, found before any work started (nothing was written);
* 3 (`EXIT_SOME_INVALID`): a batch completed, but some of its inputs were invalid and were left out; the
  summary says how many and why (the first causes);
* 1 (`EXIT_INTERNAL`): an error that is dexgys's fault, not the input's (please report it);
* 130: interrupted (Ctrl-C).
"""

from __future__ import annotations

import os
import sys

import click

from dexgys.errors import DexgysError

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_INPUT = 2
EXIT_SOME_INVALID = 3
EXIT_ABORTED = 130


class SomeInputsInvalid(DexgysError, click.ClickException):
    """A batch finished, but `invalid` of its `total` inputs were invalid (not processed): exit code 3."""

    exit_code = EXIT_SOME_INVALID

    def __init__(self, invalid: int, total: int, what: str, causes: list[str]) -> None:
        self.invalid, self.total, self.causes = invalid, total, list(causes)
        first = "; ".join(causes[:3])
        super().__init__(f"{invalid} of {total} {what} were invalid and not processed (first: {first})")


def one_line(text: str) -> str:
    """A message on one line: line breaks inside it become '; ' (a log line must not be cut in two)."""
    parts = [p.strip() for p in str(text).splitlines() if p.strip()]
    return "; ".join(parts) if parts else "(no message)"


def _usage_line(exc: click.UsageError) -> str:
    hint = ""
    if exc.ctx is not None:
        hint = f" (see '{exc.ctx.command_path} --help')"
    return f"error: {one_line(exc.format_message())}{hint}"


def run_guarded(group: click.Group, argv: list[str]) -> int:
    """Run a click group; every known error prints as one `error: ...` line with the exit codes above."""
    try:
        code = group.main(args=argv, prog_name="dexgys", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return EXIT_ABORTED
    except KeyboardInterrupt:
        click.echo("aborted", err=True)
        return EXIT_ABORTED
    except click.exceptions.Exit as exc:  # --help, --version
        return int(exc.exit_code)
    except SomeInputsInvalid as exc:
        click.echo(f"error: {one_line(exc.format_message())}", err=True)
        return EXIT_SOME_INVALID
    except click.UsageError as exc:
        click.echo(_usage_line(exc), err=True)
        return EXIT_INPUT
    except click.ClickException as exc:
        # The commands raise ClickException for bad input only (found before the work): one code for all of it.
        click.echo(f"error: {one_line(exc.format_message())}", err=True)
        return EXIT_INPUT
    except DexgysError as exc:  # every error dexgys raises on purpose: one root, caught once
        click.echo(f"error: {one_line(str(exc))}", err=True)
        return EXIT_INPUT
    except MemoryError:
        click.echo("error: out of memory; ask for less work at once (fewer grasps, a smaller mesh)", err=True)
        return EXIT_INTERNAL
    except Exception as exc:  # a bug: one line by default, the traceback on request
        if os.environ.get("DEXGYS_DEBUG"):
            raise
        click.echo(
            f"error: internal error ({type(exc).__name__}: {one_line(str(exc))}); this is a dexgys bug, "
            "please report it (set DEXGYS_DEBUG=1 to see the traceback)",
            err=True,
        )
        return EXIT_INTERNAL
    finally:
        sys.stderr.flush()
    # click returns --help's and --version's exit code; a command's own return value is not an exit code.
    return code if isinstance(code, int) and not isinstance(code, bool) else EXIT_OK
